from rlpractice import nb


def test_show_source_prints_plain_text_outside_notebooks(capsys):
    nb.show_source(nb.in_colab)
    out = capsys.readouterr().out
    assert out.startswith("def in_colab()") and "google.colab" in out


def test_source_of_builtin_is_a_clear_error():
    import pytest

    with pytest.raises(ValueError, match="cannot show the source"):
        nb.source_of(len)


def test_not_in_colab_or_notebook_here():
    assert nb.in_colab() is False
    assert nb.in_notebook() is False


def test_progress_counts():
    assert sum(nb.progress(range(5), disable=True)) == 10
