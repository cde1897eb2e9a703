"""rlpractice: companion package of *Selected topics in reinforcement learning: practical hands-on*.

Importing the package is cheap: torch, transformers and the chapter modules load only when used,
e.g. `from rlpractice import cartpole` or `import rlpractice.irl`.
"""

from rlpractice.budget import BUDGETS, budget, current_budget, using_budget

__all__ = ["BUDGETS", "budget", "current_budget", "using_budget"]
__version__ = "0.1.0"
