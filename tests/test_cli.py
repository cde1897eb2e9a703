import json

import pytest

from rlpractice import cli


def test_list_names_every_chapter(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for chapter in ("cartpole", "irl", "soccer", "rlhf"):
        assert chapter in out


def test_every_chapter_has_an_experiment_module():
    import importlib

    for module, _ in cli.CHAPTERS.values():
        assert callable(importlib.import_module(module).run)


def test_unknown_chapter_and_bad_budget_are_rejected(capsys):
    with pytest.raises(SystemExit):
        cli.main(["run", "chess"])
    with pytest.raises(SystemExit):
        cli.main(["run", "cartpole", "--budget", "huge"])
    with pytest.raises(ValueError, match="unknown chapter"):
        cli.run_chapter("chess")
    with pytest.raises(ValueError, match="seed"):
        cli.run_chapter("cartpole", seed=-1)


def test_write_metrics_is_valid_json(tmp_path):
    path = tmp_path / "metrics.json"
    cli.write_metrics(path, {"a": 1, "b": [1.5]})
    assert json.loads(path.read_text()) == {"a": 1, "b": [1.5]}
    assert not list(tmp_path.glob("*.tmp"))
