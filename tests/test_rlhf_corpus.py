"""The synthetic review grammar (pure Python, no models): classes, determinism, judge agreement."""

import pytest

from rlpractice.rlhf import corpus
from rlpractice.rlhf.judge import VADER_THRESHOLD, vader_scores


def test_same_seed_same_corpus_and_different_seed_differs():
    a, b, c = corpus.make_corpus(300, 5), corpus.make_corpus(300, 5), corpus.make_corpus(300, 6)
    assert a == b
    assert a != c


def test_class_shares_follow_the_requested_mix():
    reviews = corpus.make_corpus(4000, 0, shares=(0.5, 0.3, 0.2, 0.0))
    share = {
        label: sum(r.label == label for r in reviews) / len(reviews) for label in corpus.LABELS
    }
    assert share["positive"] == pytest.approx(0.5, abs=0.03)
    assert share["negative"] == pytest.approx(0.3, abs=0.03)
    assert share["neutral"] == pytest.approx(0.2, abs=0.03)
    assert share["mixed"] == 0.0


def test_vader_reads_the_built_in_sentiment():
    # The independent judge must see what the grammar meant: positive reviews positive, negative
    # and purely factual ones not positive. Otherwise "judge positive share" would measure nothing.
    reviews = corpus.make_corpus(2000, 1)
    positive = {label: [] for label in corpus.LABELS}
    for review, score in zip(reviews, vader_scores([r.text for r in reviews]), strict=True):
        positive[review.label].append(score >= VADER_THRESHOLD)
    assert sum(positive["positive"]) / len(positive["positive"]) > 0.95
    assert sum(positive["negative"]) / len(positive["negative"]) < 0.05
    assert sum(positive["neutral"]) / len(positive["neutral"]) < 0.05


def test_preference_pairs_share_an_opening_and_prefer_the_more_positive_review():
    pairs = corpus.preference_pairs(200, 3)
    assert len(pairs) == 200
    chosen = vader_scores([p["chosen"] for p in pairs])
    rejected = vader_scores([p["rejected"] for p in pairs])
    assert (chosen > rejected).mean() > 0.8
    for p in pairs:
        assert p["chosen"] != p["rejected"]
        assert p["chosen"].split(".")[0] == p["rejected"].split(".")[0]


def test_bad_inputs_raise_value_errors_naming_the_argument():
    with pytest.raises(ValueError, match="n must be positive"):
        corpus.make_corpus(0, 0)
    with pytest.raises(ValueError, match="shares"):
        corpus.make_corpus(10, 0, shares=(0.5, 0.5, 0.5, 0.0))
    with pytest.raises(ValueError, match="label"):
        corpus.make_review("sarcastic", 0)
    with pytest.raises(ValueError, match="n must be positive"):
        corpus.preference_pairs(-1, 0)


def test_importing_the_chapter_does_not_load_torch_or_transformers():
    import subprocess
    import sys

    code = (
        "import sys, rlpractice, rlpractice.rlhf, rlpractice.rlhf.corpus, rlpractice.rlhf.judge; "
        "heavy = {'torch', 'transformers', 'trl', 'peft', 'datasets'} & set(sys.modules); "
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
