"""Two profiles, one pipeline: the book's hub models (`full`) or a small offline stand-in (`tiny`).

`load_profile` returns the same objects either way (policy, tokenizer, reference, prompts, reward),
so every later step (reward model, RL fine-tuning, judging) runs one code path.

The `tiny` profile is built on first use into a cache folder and loaded from there afterwards:
1. a synthetic review corpus (`rlpractice.rlhf.corpus`),
2. a byte-level BPE tokenizer trained on it with `tokenizers`,
3. a 2-layer GPT-2 (about 0.5M parameters) pretrained on the corpus,
4. a sentiment classifier (NEGATIVE, POSITIVE) fine-tuned from that GPT-2, the stand-in for
   `lvwerra/distilbert-imdb`.
The models are saved to disk and loaded back: with `beta > 0` the TRL trainers rebuild the
reference model from the policy's `name_or_path`, which an in-memory model does not have.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import urllib.request
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlpractice.repro import make_rng
from rlpractice.rlhf import corpus as corpus_mod

PROFILES: tuple[str, ...] = ("auto", "tiny", "full")
PROFILE_ENV = "RLPRACTICE_RLHF_PROFILE"
CACHE_ENV = "RLPRACTICE_CACHE"
TINY_VERSION = "v1"

# The book's models and data (Hugging Face Hub ids).
FULL = {
    "policy": "lvwerra/gpt2-imdb",
    "classifier": "lvwerra/distilbert-imdb",
    "dataset": "stanfordnlp/imdb",
}

# Sizes of the tiny build (a 2-layer, 128-wide GPT-2 of about 0.4M parameters).
TINY = {
    "n_reviews": 20_000,
    "vocab_size": 700,
    "n_positions": 64,
    "n_embd": 128,
    "n_layer": 2,
    "n_head": 4,
    "n_inner": 256,
    "lm_steps": 300,
    "lm_batch": 32,
    "lm_lr": 3e-3,
    "classifier_steps": 80,
    "classifier_lr": 1e-3,
    "n_prompts": 2_000,
    "max_new_tokens": 20,
}


@dataclass
class Profile:
    """Everything the RLHF pipeline needs, whichever profile built it.

    `policy` and `reference` are two copies of the pretrained causal LM (the reference stays
    frozen); `prompts` / `test_prompts` are `datasets.Dataset`s with a text column `prompt`;
    `reward` is a reward function `(prompts, completions, **kwargs) -> list[float]`; left out, it
    is the classifier's POSITIVE logit, chosen by label name here for every profile (index 0 is
    NEGATIVE for the book's classifier). `pairs(n, seed, split)` makes preference pairs.
    """

    name: str
    policy: Any
    tokenizer: Any
    reference: Any
    prompts: Any
    test_prompts: Any
    classifier: Any
    classifier_tokenizer: Any
    path: str
    max_new_tokens: int
    learning_rate: float
    pairs: Any = field(repr=False)
    reward: Any = None
    corpus: list | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.reward is None:
            from rlpractice.rlhf.reward import ClassifierReward

            self.reward = ClassifierReward(
                self.classifier, self.classifier_tokenizer, label="POSITIVE"
            )

    @property
    def context_length(self) -> int:
        """Longest sequence (prompt + response, in tokens) the policy can read."""
        config = self.policy.config
        return int(getattr(config, "n_positions", None) or config.max_position_embeddings)


def _set_quiet_defaults(profile: str) -> None:
    # Load reports, weight-loading bars and dataset-map bars drown the lesson; our own bars stay.
    # (Telemetry and tokenizer-thread settings are made when `rlpractice.rlhf` is imported.)
    import datasets
    import transformers

    transformers.logging.set_verbosity_error()
    transformers.utils.logging.disable_progress_bar()
    datasets.disable_progress_bars()
    if profile == "tiny":
        import torch

        # One thread measured faster than two for the 0.4M-parameter model (thread overhead
        # exceeds the work per op); the book's models on a CPU are left to torch's default.
        torch.set_num_threads(int(os.environ.get("RLPRACTICE_TORCH_THREADS", "1")))


def cache_root(cache_dir: str | Path | None = None) -> Path:
    """The cache folder: `cache_dir`, else `$RLPRACTICE_CACHE`, else `~/.cache/rlpractice`."""
    if cache_dir is not None:
        return Path(cache_dir).expanduser()
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "rlpractice"


def _offline_by_env() -> bool:
    return any(
        os.environ.get(key, "").strip().lower() in {"1", "true", "yes", "on"}
        for key in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")
    )


def hub_reachable(
    timeout: float = 2.5, url: str = "https://huggingface.co/api/models/gpt2"
) -> bool:
    """Whether the Hugging Face Hub answers an HTTP HEAD within `timeout` seconds.

    `HF_HUB_OFFLINE=1` answers False at once. The request runs in a daemon thread joined with a
    deadline, because name resolution ignores socket timeouts and could otherwise hang.
    """
    if _offline_by_env():
        return False
    answered: list[bool] = []

    def probe() -> None:
        try:
            request = urllib.request.Request(url, method="HEAD")
            with urllib.request.urlopen(request, timeout=timeout) as response:
                answered.append(response.status < 500)
        except Exception:  # any failure (DNS, refused, TLS, HTTP error) means "not usable"
            answered.append(False)

    thread = threading.Thread(target=probe, daemon=True)
    thread.start()
    thread.join(timeout + 0.5)
    return bool(answered and answered[0])


def resolve_profile(name: str = "auto") -> str:
    """`tiny` or `full`: the argument, else `$RLPRACTICE_RLHF_PROFILE`, else hub detection."""
    if name not in PROFILES:
        raise ValueError(f"name must be one of {', '.join(PROFILES)}, got {name!r}")
    if name == "auto":
        env = os.environ.get(PROFILE_ENV, "").strip().lower()
        if env:
            if env not in PROFILES:
                raise ValueError(f"{PROFILE_ENV} must be one of {', '.join(PROFILES)}, got {env!r}")
            name = env
    if name != "auto":
        return name
    if hub_reachable():
        return "full"
    print("rlpractice.rlhf: the Hugging Face Hub is not reachable; using the offline tiny profile")
    return "tiny"


def load_profile(
    name: str = "auto", cache_dir: str | Path | None = None, *, seed: int = 0
) -> Profile:
    """Load (building on first use) the `tiny` or `full` profile; `auto` picks one.

    `seed` seeds the tiny build (corpus, pretraining, classifier); the same seed gives the same
    models. `cache_dir` overrides the cache folder (see `cache_root`). The tiny profile reads only
    local folders, so it never waits on the network whatever `HF_HUB_OFFLINE` says.

    Process-wide settings, made on purpose for a notebook: transformers' and datasets' logging and
    progress bars are quieted, and the tiny profile sets torch to one thread
    (`RLPRACTICE_TORCH_THREADS` overrides), which measured faster for its small model.
    """
    chosen = resolve_profile(name)
    _set_quiet_defaults(chosen)
    if chosen == "tiny":
        return _load_tiny(tiny_path(cache_dir, seed), seed)
    return _load_full(seed)


# --------------------------------------------------------------------------------- tiny profile


def tiny_path(cache_dir: str | Path | None = None, seed: int = 0) -> Path:
    """Folder of the tiny build for a seed (it exists once built)."""
    return cache_root(cache_dir) / f"rlhf-tiny-{TINY_VERSION}-seed{seed}"


def build_tiny(path: Path, seed: int) -> Path:
    """Build the tiny profile into `path` atomically: a temporary folder, renamed when complete.

    An interrupted build leaves only a `.tmp-*` folder that is never loaded; two builds racing
    for the same folder both succeed and one result is kept.
    """
    from rlpractice.rlhf.reward import train_classifier

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        seeds = np.random.SeedSequence(seed).spawn(5)
        reviews = corpus_mod.make_corpus(TINY["n_reviews"], np.random.default_rng(seeds[0]))
        with open(tmp / "corpus.jsonl", "w") as f:
            for review in reviews:
                f.write(json.dumps({"text": review.text, "label": review.label}) + "\n")
        tokenizer = train_tokenizer([r.text for r in reviews], TINY["vocab_size"])
        model = pretrain_lm(reviews, tokenizer, seed=int(seeds[1].generate_state(1)[0]))
        model.save_pretrained(tmp / "policy")
        tokenizer.save_pretrained(tmp / "policy")
        classifier = train_classifier(
            tmp / "policy",
            tokenizer,
            [r for r in reviews if r.label in ("positive", "negative")],
            steps=TINY["classifier_steps"],
            learning_rate=TINY["classifier_lr"],
            seed=int(seeds[2].generate_state(1)[0]),
        )
        classifier.save_pretrained(tmp / "classifier")
        tokenizer.save_pretrained(tmp / "classifier")
        held_out = corpus_mod.make_corpus(2 * TINY["n_prompts"], np.random.default_rng(seeds[3]))
        prompts = review_openings(
            [r.text for r in held_out], tokenizer, seed=np.random.default_rng(seeds[4])
        )
        (tmp / "prompts.json").write_text(json.dumps(prompts))
        (tmp / "meta.json").write_text(json.dumps({"seed": seed, "version": TINY_VERSION, **TINY}))
        try:
            tmp.rename(path)
        except OSError:  # another process finished first: keep its build
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def train_tokenizer(texts: list[str], vocab_size: int):
    """A byte-level BPE tokenizer (GPT-2's scheme) trained on `texts`, as a fast HF tokenizer.

    `<|endoftext|>` ends every review (GPT-2's convention); `<pad>` is a separate padding token so
    that masks never confuse padding with the end of a review.
    """
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, processors, trainers
    from transformers import PreTrainedTokenizerFast

    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    tok.post_processor = processors.ByteLevel(trim_offsets=False)
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        special_tokens=["<|endoftext|>", "<pad>"],
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    tok.train_from_iterator(texts, trainer)
    return PreTrainedTokenizerFast(
        tokenizer_object=tok,
        bos_token="<|endoftext|>",
        eos_token="<|endoftext|>",
        unk_token="<|endoftext|>",
        pad_token="<pad>",
        padding_side="left",
        model_max_length=TINY["n_positions"],
    )


def pretrain_lm(reviews: list, tokenizer, *, seed: int):
    """A small GPT-2 trained by next-token prediction on the reviews (each ends with EOS).

    A plain PyTorch loop: for a 0.5M-parameter model the `Trainer` machinery costs more than the
    model. Returns the model in eval mode.
    """
    import torch
    from transformers import GPT2Config, GPT2LMHeadModel

    from rlpractice.nb import progress

    torch.manual_seed(seed)
    config = GPT2Config(
        vocab_size=len(tokenizer),
        n_positions=TINY["n_positions"],
        n_embd=TINY["n_embd"],
        n_layer=TINY["n_layer"],
        n_head=TINY["n_head"],
        n_inner=TINY["n_inner"],
        resid_pdrop=0.0,
        embd_pdrop=0.0,
        attn_pdrop=0.0,
        bos_token_id=tokenizer.eos_token_id,
        eos_token_id=tokenizer.eos_token_id,
        pad_token_id=tokenizer.pad_token_id,
        # Eager attention measured faster than SDPA for this size on CPU.
        attn_implementation="eager",
    )
    model = GPT2LMHeadModel(config)
    texts = [r.text + tokenizer.eos_token for r in reviews]
    ids = tokenizer(texts, truncation=True, max_length=TINY["n_positions"])["input_ids"]
    # Batches of reviews of similar length waste little compute on padding (CPU time is scarce).
    order = np.argsort([len(x) for x in ids], kind="stable")
    batch = TINY["lm_batch"]
    batches = [order[i : i + batch] for i in range(0, len(order) - batch + 1, batch)]
    steps = TINY["lm_steps"]
    optimizer = torch.optim.AdamW(model.parameters(), lr=TINY["lm_lr"], weight_decay=0.01)
    schedule = torch.optim.lr_scheduler.OneCycleLR(
        optimizer, max_lr=TINY["lm_lr"], total_steps=steps, pct_start=0.1
    )
    rng = make_rng(seed)
    model.train()
    for _ in progress(range(steps), desc="pretraining the tiny GPT-2", leave=False):
        rows = [ids[i] for i in batches[rng.integers(len(batches))]]
        width = max(len(r) for r in rows)
        input_ids = torch.full((len(rows), width), tokenizer.pad_token_id)
        mask = torch.zeros((len(rows), width), dtype=torch.long)
        for k, row in enumerate(rows):
            input_ids[k, : len(row)] = torch.as_tensor(row)
            mask[k, : len(row)] = 1
        out = model(
            input_ids=input_ids, attention_mask=mask, labels=input_ids.masked_fill(mask == 0, -100)
        )
        optimizer.zero_grad()
        out.loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        schedule.step()
    return model.eval()


def review_openings(
    texts: list[str],
    tokenizer,
    *,
    seed: int | np.random.Generator,
    min_tokens: int = 2,
    max_tokens: int = 8,
    n: int | None = None,
) -> list[str]:
    """Prompts: the first k tokens of each review, k drawn uniformly from [min_tokens, max_tokens].

    This is the book's `LengthSampler(2, 8)` on IMDB, applied to whatever corpus a profile uses.
    """
    if not 1 <= min_tokens <= max_tokens:
        raise ValueError(f"need 1 <= min_tokens <= max_tokens, got {min_tokens}, {max_tokens}")
    rng = make_rng(seed)
    texts = texts if n is None else texts[:n]
    ids = tokenizer(texts, add_special_tokens=False, truncation=True, max_length=max_tokens)
    lengths = rng.integers(min_tokens, max_tokens + 1, size=len(texts))
    return [
        tokenizer.decode(row[:k]).strip()
        for row, k in zip(ids["input_ids"], lengths, strict=True)
        if len(row) >= min_tokens
    ]


def _split_prompts(prompts: list[str]):
    import datasets

    # `from_dict`, not `from_list`: the latter silently drops keys missing from its first row.
    half = len(prompts) // 2
    return (
        datasets.Dataset.from_dict({"prompt": prompts[:half]}),
        datasets.Dataset.from_dict({"prompt": prompts[half:]}),
    )


def _load_tiny(path: Path, seed: int) -> Profile:
    from transformers import (
        AutoModelForCausalLM,
        AutoModelForSequenceClassification,
        AutoTokenizer,
    )

    if not (path / "meta.json").exists():
        shutil.rmtree(path, ignore_errors=True)  # never trust a folder without its final marker
        print(f"rlpractice.rlhf: building the tiny profile in {path} (about a minute, once)")
        build_tiny(path, seed)
    tokenizer = AutoTokenizer.from_pretrained(path / "policy", padding_side="left")
    policy = AutoModelForCausalLM.from_pretrained(path / "policy").eval()
    reference = AutoModelForCausalLM.from_pretrained(path / "policy").eval().requires_grad_(False)
    classifier = AutoModelForSequenceClassification.from_pretrained(path / "classifier").eval()
    clf_tokenizer = AutoTokenizer.from_pretrained(path / "classifier")
    train, test = _split_prompts(json.loads((path / "prompts.json").read_text()))
    with open(path / "corpus.jsonl") as f:
        reviews = [corpus_mod.Review(**json.loads(line)) for line in f]

    def pairs(n: int, seed: int, split: str = "train") -> list[dict[str, str]]:
        offset = {"train": 0, "test": 1}[split]  # distinct streams: test pairs are never trained on
        return corpus_mod.preference_pairs(n, np.random.default_rng([seed, offset]))

    return Profile(
        name="tiny",
        policy=policy,
        tokenizer=tokenizer,
        reference=reference,
        prompts=train,
        test_prompts=test,
        classifier=classifier,
        classifier_tokenizer=clf_tokenizer,
        path=str(path / "policy"),
        max_new_tokens=TINY["max_new_tokens"],
        learning_rate=1e-4,
        pairs=pairs,
        corpus=reviews,
    )


# --------------------------------------------------------------------------------- full profile


def _load_full(seed: int) -> Profile:
    """The book's setup from the Hub: GPT-2 tuned on IMDB, DistilBERT sentiment, IMDB openings."""
    import datasets
    import torch
    from transformers import (
        AutoModelForCausalLM,
        AutoModelForSequenceClassification,
        AutoTokenizer,
    )

    # The book's models are meant for a GPU (Colab); TRL moves its own copies, these serve judging.
    device = "cuda" if torch.cuda.is_available() else "cpu"
    tokenizer = AutoTokenizer.from_pretrained(FULL["policy"], padding_side="left")
    if tokenizer.pad_token is None:
        tokenizer.pad_token = tokenizer.eos_token  # GPT-2 has no pad token
    policy = AutoModelForCausalLM.from_pretrained(FULL["policy"]).to(device).eval()
    reference = AutoModelForCausalLM.from_pretrained(FULL["policy"]).to(device).eval()
    reference.requires_grad_(False)
    classifier = AutoModelForSequenceClassification.from_pretrained(FULL["classifier"])
    classifier = classifier.to(device).eval()
    clf_tokenizer = AutoTokenizer.from_pretrained(FULL["classifier"])
    imdb_train = datasets.load_dataset(FULL["dataset"], split="train")
    imdb_test = datasets.load_dataset(FULL["dataset"], split="test")
    rng = make_rng(seed)
    # IMDB reviews run to hundreds of tokens and carry HTML breaks; openings need only the start.
    texts = [t.replace("<br />", " ")[:200] for t in imdb_train.shuffle(seed=seed)["text"][:4000]]
    openings = review_openings(texts, tokenizer, seed=rng)
    train, test = _split_prompts(openings)

    def pairs(n: int, seed: int, split: str = "train") -> list[dict[str, str]]:
        # IMDB labels (1 = positive) give pairs: a positive review is preferred to a negative one.
        data = (imdb_train if split == "train" else imdb_test).shuffle(seed=seed)
        pos = [t[:400] for t, y in zip(data["text"], data["label"], strict=True) if y == 1][:n]
        neg = [t[:400] for t, y in zip(data["text"], data["label"], strict=True) if y == 0][:n]
        return [{"chosen": c, "rejected": r} for c, r in zip(pos, neg, strict=False)]

    return Profile(
        name="full",
        policy=policy,
        tokenizer=tokenizer,
        reference=reference,
        prompts=train,
        test_prompts=test,
        classifier=classifier,
        classifier_tokenizer=clf_tokenizer,
        path=FULL["policy"],
        max_new_tokens=16,
        learning_rate=1e-5,
        pairs=pairs,
    )
