"""Rewards for RLHF: a classifier's logit as reward, and a reward model learned from preferences.

Two ways to score a response, as in the chapter:
- the book's shortcut, a sentiment classifier's POSITIVE logit (`ClassifierReward`);
- a scalar reward model r(x) trained on preference pairs with TRL's `RewardTrainer`, whose
  Bradley-Terry loss is -log sigmoid(r(chosen) - r(rejected)) (`train_reward_model`).

Both are exposed to the RL trainers as reward *functions* `(prompts, completions, **kwargs)`.
Handing TRL a two-label classifier model directly would make it read `logits[:, 0]`, which is the
NEGATIVE class for `lvwerra/distilbert-imdb`: the policy would then learn to write bad reviews.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlpractice.repro import make_rng


class ClassifierReward:
    """Reward function: the logit of one label of a sequence classifier on prompt + completion.

    `label` is a label name looked up in `model.config.label2id` ("POSITIVE") or an index. A
    one-output reward model uses index 0. `append_eos` adds the tokenizer's EOS to each text
    before scoring, as TRL's `RewardTrainer` does to every chosen/rejected text: a reward model
    trained that way reads its score at the EOS, so it must be scored the same way. Called as TRL
    calls reward functions, with extra keyword arguments it ignores; returns one float per
    completion.
    """

    def __init__(
        self,
        model,
        tokenizer,
        *,
        label: str | int = "POSITIVE",
        batch_size: int = 64,
        append_eos: bool = False,
    ):
        from rlpractice.rlhf._checks import check_int

        self.model = model
        self.tokenizer = tokenizer
        self.batch_size = check_int("batch_size", batch_size)
        self.suffix = tokenizer.eos_token if append_eos else ""
        if isinstance(label, str):
            label2id = {k.upper(): v for k, v in (model.config.label2id or {}).items()}
            if label.upper() not in label2id:
                raise ValueError(f"label {label!r} not in the classifier's labels {list(label2id)}")
            self.index = int(label2id[label.upper()])
        else:
            if isinstance(label, bool) or not 0 <= label < model.config.num_labels:
                n = model.config.num_labels
                raise ValueError(f"label index {label!r} out of range for {n} labels")
            self.index = int(label)
        self.__name__ = f"logit_{label}".lower()  # TRL logs each reward under its function's name

    def score(self, texts: list[str]) -> np.ndarray:
        """(len(texts),) logits of the chosen label, in batches, without gradients."""
        import torch

        out = []
        self.model.eval()
        device = next(self.model.parameters()).device
        for start in range(0, len(texts), self.batch_size):
            enc = self.tokenizer(
                [t + self.suffix for t in texts[start : start + self.batch_size]],
                padding=True,
                truncation=True,
                max_length=_max_length(self.model, self.tokenizer),
                padding_side="right",  # GPT-2 classifiers read the last non-pad token
                return_tensors="pt",
            ).to(device)
            with torch.inference_mode():
                out.append(self.model(**enc).logits[:, self.index].float().cpu().numpy())
        return np.concatenate(out) if out else np.zeros(0)

    def __call__(self, prompts: list[str], completions: list[str], **kwargs: Any) -> list[float]:
        texts = [p + c for p, c in zip(prompts, completions, strict=True)]
        return self.score(texts).tolist()


class ShortResponsePenalty:
    """Length control: -coef per token a response falls short of `min_tokens` (0 if long enough).

    Added next to the main reward, it removes the incentive to collapse to "A great film!".
    """

    def __init__(self, min_tokens: int, coef: float = 0.5):
        if min_tokens < 0 or coef < 0:
            raise ValueError(f"min_tokens and coef must be >= 0, got {min_tokens}, {coef}")
        self.min_tokens, self.coef = min_tokens, coef
        self.__name__ = "short_response_penalty"

    def __call__(self, prompts, completions, completion_ids=None, **kwargs: Any) -> list[float]:
        if completion_ids is None:
            raise ValueError("completion_ids is required (TRL passes it)")
        return [-self.coef * max(0, self.min_tokens - len(ids)) for ids in completion_ids]


def _max_length(model, tokenizer) -> int:
    config = model.config
    n = getattr(config, "n_positions", None) or getattr(config, "max_position_embeddings", None)
    return int(min(n or 512, tokenizer.model_max_length or 512))


def train_classifier(
    policy_path: str | Path,
    tokenizer,
    reviews: list,
    *,
    steps: int,
    learning_rate: float,
    seed: int,
    batch_size: int = 32,
):
    """A (NEGATIVE, POSITIVE) sentiment classifier fine-tuned from the pretrained LM's weights.

    The tiny profile's stand-in for `lvwerra/distilbert-imdb`; label 1 is POSITIVE as there.
    `reviews`: `corpus.Review`s labelled "positive" or "negative". Returns the model in eval mode.
    """
    import torch
    from transformers import AutoModelForSequenceClassification

    torch.manual_seed(seed)
    model = AutoModelForSequenceClassification.from_pretrained(
        policy_path,
        num_labels=2,
        id2label={0: "NEGATIVE", 1: "POSITIVE"},
        label2id={"NEGATIVE": 0, "POSITIVE": 1},
    )
    model.config.pad_token_id = tokenizer.pad_token_id
    enc = tokenizer(
        [r.text for r in reviews],
        padding="longest",
        truncation=True,
        max_length=_max_length(model, tokenizer),
        padding_side="right",
        return_tensors="pt",
    )
    y = torch.tensor([int(r.label == "positive") for r in reviews])
    optimizer = torch.optim.AdamW(model.parameters(), lr=learning_rate)
    rng = make_rng(seed)
    model.train()
    for _ in range(steps):
        idx = torch.as_tensor(rng.choice(len(y), size=batch_size, replace=False))
        width = int(enc["attention_mask"][idx].sum(1).max())
        out = model(
            input_ids=enc["input_ids"][idx, :width],
            attention_mask=enc["attention_mask"][idx, :width],
            labels=y[idx],
        )
        optimizer.zero_grad()
        out.loss.backward()
        optimizer.step()
    return model.eval()


@dataclass
class RewardModelResult:
    """A trained reward model: `model` (one-logit classifier), `reward` (its reward function),
    `history` (training loss per logged step), `accuracy` (share of held-out pairs ranked right)."""

    model: Any
    tokenizer: Any
    reward: ClassifierReward
    history: list[dict] = field(default_factory=list)
    accuracy: float = float("nan")


def pairwise_accuracy(reward: ClassifierReward, pairs: list[dict[str, str]]) -> float:
    """Share of pairs with r(chosen) > r(rejected): 0.5 is chance, 1.0 a perfect ranking."""
    if not pairs:
        raise ValueError("pairs must not be empty")
    chosen = reward.score([p["chosen"] for p in pairs])
    rejected = reward.score([p["rejected"] for p in pairs])
    return float(np.mean(chosen > rejected))


def train_reward_model(
    profile,
    *,
    steps: int = 100,
    seed: int = 0,
    n_pairs: int = 2000,
    n_test_pairs: int = 500,
    batch_size: int = 32,
    learning_rate: float = 1e-3,
    output_dir: str | Path | None = None,
    show_progress: bool = True,
) -> RewardModelResult:
    """Train r(x) on preference pairs with TRL's `RewardTrainer` (Bradley-Terry loss).

    The model starts from the profile's pretrained policy with a one-output head (InstructGPT
    starts its reward model from the SFT model too). Pairs come from `profile.pairs`: the corpus's
    known sentiment (tiny) or IMDB labels (full). Returns the model and its held-out accuracy.
    """
    import datasets
    from transformers import AutoModelForSequenceClassification, PrinterCallback, TrainerCallback
    from trl import RewardConfig, RewardTrainer

    from rlpractice.nb import progress
    from rlpractice.rlhf._checks import check_int, check_positive

    for name, value in {
        "steps": steps,
        "n_pairs": n_pairs,
        "n_test_pairs": n_test_pairs,
        "batch_size": batch_size,
    }.items():
        check_int(name, value)
    check_positive("learning_rate", learning_rate)
    train_pairs = profile.pairs(n_pairs, seed, "train")
    test_pairs = profile.pairs(n_test_pairs, seed, "test")
    dataset = datasets.Dataset.from_dict(
        {k: [p[k] for p in train_pairs] for k in ("chosen", "rejected")}
    )
    model = AutoModelForSequenceClassification.from_pretrained(profile.path, num_labels=1)
    model.config.pad_token_id = profile.tokenizer.pad_token_id
    history: list[dict] = []

    bar = progress(total=steps, desc="reward model", disable=not show_progress)

    class _Record(TrainerCallback):
        def on_log(self, args, state, control, logs=None, **kwargs):
            if logs and "loss" in logs:
                history.append({"step": state.global_step, "loss": float(logs["loss"])})
                bar.update(state.global_step - bar.n)
                bar.set_postfix(loss=f"{float(logs['loss']):.3f}")

    with tempfile.TemporaryDirectory() as tmp:
        config = RewardConfig(
            output_dir=str(output_dir or tmp),
            max_steps=steps,
            per_device_train_batch_size=batch_size,
            learning_rate=learning_rate,
            logging_steps=max(1, steps // 20),
            save_strategy="no",
            report_to="none",
            bf16=False,  # TRL defaults to bf16, an error on CPU
            dataloader_pin_memory=False,
            activation_checkpointing=False,
            max_length=_max_length(model, profile.tokenizer),
            pad_to_multiple_of=None,
            seed=seed,
            disable_tqdm=True,
        )
        trainer = RewardTrainer(
            model=model,
            args=config,
            train_dataset=dataset,
            processing_class=profile.tokenizer,
            callbacks=[_Record()],
        )
        trainer.remove_callback(PrinterCallback)  # it prints every log dict; the bar is enough
        trainer.train()
        bar.close()
    model = trainer.model.eval()
    reward = ClassifierReward(model, profile.tokenizer, label=0, append_eos=True)
    reward.__name__ = "reward_model"
    return RewardModelResult(
        model=model,
        tokenizer=profile.tokenizer,
        reward=reward,
        history=history,
        accuracy=pairwise_accuracy(reward, test_pairs),
    )
