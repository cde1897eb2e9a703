"""RL fine-tuning of the policy with current TRL: RLOO or GRPO, KL to a frozen reference, LoRA.

Both algorithms sample G responses y_1..y_G per prompt x and push up the log-probability of the
better-than-average ones:
- RLOO (Ahmadian et al., 2024): REINFORCE whose baseline for y_i is the mean reward of the *other*
  G-1 responses, b_i = (sum_j r_j - r_i) / (G - 1), the leave-one-out version of chapter 1's
  baseline. The KL penalty enters the reward: r_i <- r_i - beta * sum_t log(pi / pi_ref).
- GRPO (Shao et al., 2024): advantage (r_i - mean(r)) / std(r) within the group, a PPO-style
  clipped ratio, and beta * KL(pi || pi_ref) added to the loss per token.

Pitfalls of this stack handled here: `bf16=False` (TRL's default bf16 fails on CPU),
`dataloader_pin_memory=False`, no activation checkpointing (slower on CPU), no padding to
multiples of 128 (past the tiny model's context), batch divisible by the group size, and a
learning rate fitted to the model (TRL's 1e-6 default barely moves the tiny model in 100 steps).
"""

from __future__ import annotations

import copy
import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ALGORITHMS: tuple[str, ...] = ("rloo", "grpo")


@dataclass
class RLHFResult:
    """A fine-tuned policy and its training curves.

    `model`: the trained causal LM (a LoRA adapter merged in); `history`: one dict per optimizer
    step with `step`, `reward` (mean training reward of the step's samples), `kl` (TRL's per-token
    KL estimate to the reference; NaN when beta = 0, where TRL skips the reference), `length`
    (mean response tokens); `trainable_parameters` / `total_parameters` of the trained module;
    `cpu_seconds` / `wall_seconds` of `trainer.train()`.
    """

    model: Any
    algorithm: str
    history: list[dict] = field(default_factory=list)
    beta: float = 0.0
    lora: bool = False
    trainable_parameters: int = 0
    total_parameters: int = 0
    cpu_seconds: float = 0.0
    wall_seconds: float = 0.0
    output_dir: str | None = None

    def curves(self):
        """`history` as a pandas DataFrame indexed by step."""
        import pandas as pd

        return pd.DataFrame(self.history).set_index("step")


def _make_callbacks(history: list[dict], steps: int, show_progress: bool):
    from transformers import TrainerCallback

    from rlpractice.nb import progress

    class RecordHistory(TrainerCallback):
        """Copies TRL's per-step logs into `history` and drives one progress bar."""

        def on_train_begin(self, args, state, control, **kwargs):
            self.bar = progress(
                total=steps,
                initial=state.global_step,
                desc="RL fine-tuning",
                disable=not show_progress,
            )

        def on_log(self, args, state, control, logs=None, **kwargs):
            if not logs or "reward" not in logs:
                return
            row = {
                "step": state.global_step,
                "reward": float(logs["reward"]),
                "kl": float(logs.get("kl", math.nan)),
                "length": float(logs.get("completions/mean_length", math.nan)),
            }
            history.append(row)
            self.bar.update(state.global_step - self.bar.n)
            self.bar.set_postfix(reward=f"{row['reward']:.2f}", kl=f"{row['kl']:.2f}")

        def on_train_end(self, args, state, control, **kwargs):
            self.bar.close()

    return [RecordHistory()]


def finetune(
    profile,
    *,
    algorithm: str = "rloo",
    steps: int,
    seed: int = 0,
    lora: bool = False,
    beta: float = 0.2,
    learning_rate: float | None = None,
    batch_size: int = 32,
    num_generations: int = 8,
    max_new_tokens: int | None = None,
    reward=None,
    min_length: int = 0,
    length_coef: float = 0.5,
    lora_r: int = 8,
    lora_alpha: int = 16,
    output_dir: str | Path | None = None,
    save_steps: int | None = None,
    resume_from_checkpoint: str | bool | None = None,
    callbacks: list | None = None,
    report_to: str = "none",
    show_progress: bool = True,
) -> RLHFResult:
    """Fine-tune a copy of `profile.policy` with TRL's RLOO or GRPO trainer; return the result.

    `steps`: optimizer steps, each on `batch_size` responses = `batch_size / num_generations`
    prompts x `num_generations` samples. `beta`: KL coefficient to the frozen reference.
    `reward`: a reward function `(prompts, completions, **kwargs)` (default `profile.reward`, the
    classifier's POSITIVE logit) or a list of them. `min_length` > 0 adds `ShortResponsePenalty`,
    a length control. `lora`: train a LoRA adapter (rank `lora_r`) on the attention projections
    instead of all weights; the adapter is merged into the returned model. `learning_rate`
    defaults to the profile's (1e-4 tiny; x10 with LoRA, which trains far fewer weights).
    `save_steps` writes checkpoints to `output_dir`; `resume_from_checkpoint` (a path or True for
    the latest in `output_dir`) continues an interrupted run with the same arguments.
    `report_to="wandb"` turns on optional logging; off by default.
    """
    from rlpractice.rlhf._checks import check_int, check_nonnegative, check_positive
    from rlpractice.rlhf.judge import check_prompts
    from rlpractice.rlhf.reward import ShortResponsePenalty

    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    check_int("steps", steps)
    check_int("batch_size", batch_size)
    check_int("num_generations", num_generations, minimum=2)
    if batch_size % num_generations:
        raise ValueError(
            f"batch_size ({batch_size}) must be divisible by num_generations ({num_generations})"
        )
    check_nonnegative("beta", beta)
    check_int("seed", seed, minimum=0)
    if resume_from_checkpoint and output_dir is None:
        raise ValueError("resume_from_checkpoint needs the output_dir of the interrupted run")
    max_new_tokens = profile.max_new_tokens if max_new_tokens is None else max_new_tokens
    check_prompts(
        profile.tokenizer, profile.prompts["prompt"], max_new_tokens, profile.context_length
    )
    if learning_rate is None:
        learning_rate = profile.learning_rate * (10 if lora else 1)
    check_positive("learning_rate", learning_rate)

    reward_funcs = list(reward) if isinstance(reward, (list, tuple)) else [reward or profile.reward]
    if min_length > 0:
        reward_funcs.append(ShortResponsePenalty(min_length, length_coef))

    with tempfile.TemporaryDirectory() as tmp:
        out = str(output_dir) if output_dir is not None else tmp
        trainer = _make_trainer(
            profile,
            algorithm=algorithm,
            reward_funcs=reward_funcs,
            out=out,
            steps=steps,
            seed=seed,
            lora=lora,
            beta=beta,
            learning_rate=learning_rate,
            batch_size=batch_size,
            num_generations=num_generations,
            max_new_tokens=max_new_tokens,
            lora_r=lora_r,
            lora_alpha=lora_alpha,
            save_steps=save_steps,
            report_to=report_to,
        )
        history: list[dict] = []
        for callback in _make_callbacks(history, steps, show_progress) + list(callbacks or []):
            trainer.add_callback(callback)
        model = trainer.model
        trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
        total = sum(p.numel() for p in model.parameters())
        cpu0, wall0 = time.process_time(), time.perf_counter()
        trainer.train(resume_from_checkpoint=resume_from_checkpoint)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    model = trainer.model
    if lora:
        model = model.merge_and_unload()
    return RLHFResult(
        model=model.eval(),
        algorithm=algorithm,
        history=history,
        beta=beta,
        lora=lora,
        trainable_parameters=trainable,
        total_parameters=total,
        cpu_seconds=cpu,
        wall_seconds=wall,
        output_dir=str(output_dir) if output_dir is not None else None,
    )


def _make_trainer(
    profile,
    *,
    algorithm: str,
    reward_funcs: list,
    out: str,
    steps: int,
    seed: int,
    lora: bool,
    beta: float,
    learning_rate: float,
    batch_size: int,
    num_generations: int,
    max_new_tokens: int,
    lora_r: int,
    lora_alpha: int,
    save_steps: int | None,
    report_to: str,
):
    from transformers import PrinterCallback, ProgressCallback
    from trl import GRPOConfig, GRPOTrainer, RLOOConfig, RLOOTrainer

    config_cls, trainer_cls = {
        "rloo": (RLOOConfig, RLOOTrainer),
        "grpo": (GRPOConfig, GRPOTrainer),
    }[algorithm]
    config = config_cls(
        output_dir=out,
        max_steps=steps,
        per_device_train_batch_size=batch_size,
        num_generations=num_generations,
        max_completion_length=max_new_tokens,
        learning_rate=learning_rate,
        lr_scheduler_type="constant",
        beta=beta,
        seed=seed,
        bf16=False,
        dataloader_pin_memory=False,
        activation_checkpointing=False,
        pad_to_multiple_of=None,
        disable_dropout=True,
        logging_steps=1,
        save_strategy="steps" if save_steps else "no",
        save_steps=save_steps or 500,
        report_to=report_to,
    )
    peft_config = None
    if lora:
        from peft import LoraConfig

        peft_config = LoraConfig(
            r=lora_r,
            lora_alpha=lora_alpha,
            lora_dropout=0.0,
            target_modules=["c_attn"],  # GPT-2's fused query/key/value projection
            fan_in_fan_out=True,  # GPT-2 stores it as a Conv1D, weights transposed
            task_type="CAUSAL_LM",
        )
    # A copy, so the profile's policy stays the untouched base model for later runs; its
    # `name_or_path` still points at the saved weights, from which TRL rebuilds the reference.
    policy = copy.deepcopy(profile.policy).train()
    trainer = trainer_cls(
        model=policy,
        reward_funcs=reward_funcs,
        args=config,
        train_dataset=profile.prompts,
        processing_class=profile.tokenizer,
        peft_config=peft_config,
    )
    # One progress bar of our own instead of Trainer's, which prints every step's log dict.
    trainer.remove_callback(ProgressCallback)
    trainer.remove_callback(PrinterCallback)
    return trainer
