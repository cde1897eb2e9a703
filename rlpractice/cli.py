"""`rlpractice run CHAPTER --budget B --seed N --out DIR`: a chapter's experiments, headless.

Writes the figures (PNG) and `metrics.json` into DIR (default `results/CHAPTER/`).
`rlpractice list` names the chapters.
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import sys
import time
from pathlib import Path

from rlpractice.budget import BUDGETS, using_budget

# name -> (experiment module, one-line description); each module defines run(out_dir, seed) -> dict
CHAPTERS: dict[str, tuple[str, str]] = {
    "cartpole": (
        "rlpractice.experiments.cartpole",
        "1. CartPole with REINFORCE, with and without observation noise",
    ),
    "irl": (
        "rlpractice.experiments.irl",
        "2. Grid-world inverse RL: Ng & Russell's LP IRL and max-causal-entropy IRL",
    ),
    "soccer": (
        "rlpractice.experiments.soccer",
        "3. Littman's soccer: minimax-Q against Q-learning",
    ),
    "rlhf": (
        "rlpractice.experiments.rlhf",
        "4. RLHF: a language model tuned toward positive reviews (TRL, PEFT)",
    ),
}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rlpractice", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="name the chapters")
    run = sub.add_parser("run", help="run a chapter's experiments headless")
    run.add_argument("chapter", choices=sorted(CHAPTERS), help="which chapter")
    run.add_argument(
        "--budget", choices=BUDGETS, default="full", help="compute budget (default: full)"
    )
    run.add_argument("--seed", type=int, default=0, help="base random seed (default: 0)")
    run.add_argument(
        "--out", type=Path, default=None, help="output folder (default: results/CHAPTER)"
    )
    return parser


def write_metrics(path: Path, metrics: dict) -> None:
    """Write JSON atomically, so an interrupted run never leaves a half-written file."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(metrics, indent=2, sort_keys=True, default=float) + "\n")
    tmp.replace(path)


def run_chapter(
    chapter: str, *, budget: str = "full", seed: int = 0, out: Path | None = None
) -> dict:
    """Run one chapter's experiments and write `metrics.json`; returns the metrics."""
    if chapter not in CHAPTERS:
        raise ValueError(
            f"unknown chapter {chapter!r}: choose one of {', '.join(sorted(CHAPTERS))}"
        )
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    out = Path(out) if out is not None else Path("results") / chapter
    out.mkdir(parents=True, exist_ok=True)
    module = importlib.import_module(CHAPTERS[chapter][0])
    start = time.perf_counter()
    with using_budget(budget):
        metrics = module.run(out, seed)
    metrics = {
        "chapter": chapter,
        "budget": budget,
        "seed": seed,
        "wall_seconds": round(time.perf_counter() - start, 3),
        "python": platform.python_version(),
        "figures": sorted(p.name for p in out.glob("*.png")),
        **metrics,
    }
    write_metrics(out / "metrics.json", metrics)
    return metrics


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "list":
        for name, (_, description) in CHAPTERS.items():
            print(f"{name:10s} {description}")
        return 0
    out = args.out if args.out is not None else Path("results") / args.chapter
    try:
        metrics = run_chapter(args.chapter, budget=args.budget, seed=args.seed, out=out)
    except KeyboardInterrupt:
        print(f"\ninterrupted: figures saved so far are in {out}/", file=sys.stderr)
        return 130
    except ValueError as exc:
        print(f"rlpractice: error: {exc}", file=sys.stderr)
        return 2
    n_figures, seconds = len(metrics["figures"]), metrics["wall_seconds"]
    print(f"wrote {out / 'metrics.json'} and {n_figures} figure(s) in {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
