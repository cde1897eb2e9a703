"""Headless experiments behind `rlpractice run CHAPTER`.

Each module `rlpractice.experiments.<chapter>` defines `run(out_dir, seed) -> dict`: it runs the
chapter's experiments at the current budget (`rlpractice.budget`), saves its figures into
`out_dir` and returns JSON-serialisable metrics. They call down into the chapter modules.
"""
