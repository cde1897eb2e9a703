"""Notebook helpers: show the package's source, detect Colab, progress bars that suit both."""

from __future__ import annotations

import inspect
import os
import sys
from collections.abc import Iterable
from typing import Any


def in_colab() -> bool:
    """True when running inside Google Colab."""
    return "google.colab" in sys.modules or "COLAB_RELEASE_TAG" in os.environ


def in_notebook() -> bool:
    """True inside a Jupyter kernel (including Colab), False in a terminal or under plain pytest."""
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and shell.__class__.__name__ in {"ZMQInteractiveShell", "Shell"}


def source_of(obj: Any) -> str:
    """The source code of a function, class or module, as a string."""
    try:
        return inspect.getsource(obj)
    except (TypeError, OSError) as exc:
        raise ValueError(f"cannot show the source of {obj!r}: {exc}") from None


def show_source(obj: Any) -> None:
    """Print `obj`'s source: syntax-highlighted in a notebook, plain text elsewhere.

    The notebooks use it so that readers see exactly the code that the tests and the CLI run.
    """
    code = source_of(obj)
    if in_notebook():
        from IPython.display import HTML, display
        from pygments import highlight
        from pygments.formatters import HtmlFormatter
        from pygments.lexers import PythonLexer

        formatter = HtmlFormatter(noclasses=True, style="friendly")
        display(HTML(highlight(code, PythonLexer(), formatter)))
    else:
        print(code)


def progress(iterable: Iterable | None = None, **kwargs: Any):
    """A tqdm progress bar: a widget in notebooks, text in terminals, quiet when `disable=True`.

    Honors `TQDM_DISABLE=1` (tqdm's own variable) so headless runs can switch bars off.
    """
    from tqdm.auto import tqdm

    kwargs.setdefault("dynamic_ncols", True)
    return tqdm(iterable, **kwargs)
