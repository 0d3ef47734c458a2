"""Supervised fine-tuning on TRL's ``SFTTrainer``: our code is the data, the checks and the run folder.

A run folder holds ``config.yaml`` (the resolved config), ``tokenizer/`` (as used from the first
step, so a resumed run tokenizes the same), ``checkpoint-N/`` (Trainer checkpoints, resumable), and
at the end the final model with its tokenizer and ``alphaspace.json`` (encoding, model), ``loss.png``
and ``log_history.json``.

Every check that can fail (dataset, encoding, tokenizer, config) runs before the first step.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from alphaspace.train.config import ConfigError, TrainConfig
from alphaspace.train.model import (
    PRESETS,
    CheckpointError,
    check_semantic_tokens,
    extend_tokenizer,
    random_model,
    read_metadata,
    resize_embeddings,
    write_metadata,
)

TOKENIZER_DIR = "tokenizer"


@dataclass
class TrainResult:
    run_dir: Path
    steps: int  # the model's step count at the end
    seconds: float
    train_tokens: int  # the input tokens of the steps this run trained (a resumed run's own)
    eval_loss: float | None
    stopped_by_budget: bool
    cpu_seconds: float = 0.0
    threads: int = 1
    resumed_at: int = 0  # the step a resumed run started from (0: a fresh run)

    def describe(self) -> str:
        speed = self.train_tokens / self.seconds if self.seconds else 0.0
        loss = f"{self.eval_loss:.4f}" if self.eval_loss is not None else "n/a"
        budget = " (stopped by the time budget)" if self.stopped_by_budget else ""
        steps = f"steps {self.resumed_at + 1}-{self.steps}" if self.resumed_at else f"{self.steps} steps"
        return (
            f"trained {steps} in {self.seconds / 60:.1f} min{budget}: {self.train_tokens} tokens "
            f"({speed:.0f} tokens/s), eval loss {loss}\n"
            f"CPU time {self.cpu_seconds / 60:.1f} min on {self.threads} threads "
            f"({self.cpu_seconds / max(self.seconds, 1e-9):.2f} cores busy on average)\nmodel: {self.run_dir}"
        )


# ---------------------------------------------------------------------------------------------
# Data


def load_conversations(config: TrainConfig) -> tuple[Any, Any, str]:
    """(train, validation) as datasets with one ``messages`` column, and the dataset's encoding."""
    from alphaspace.dataset import load, read_info

    path = Path(config.dataset)
    info = read_info(path)
    encoding = str(info.get("config", {}).get("encoding", ""))
    if config.encoding and encoding != config.encoding:
        raise ConfigError(
            f"dataset {path} is in the {encoding!r} encoding, but the config asks for {config.encoding!r}"
        )
    splits = load(path)
    if "train" not in splits:
        raise ConfigError(f"dataset {path} has no train split")

    def messages(split: Any, limit: int) -> Any:
        if limit:
            split = split.select(range(min(limit, len(split))))
        split = split.select_columns(["Conversation"]).rename_column("Conversation", "messages")
        return split

    train = messages(splits["train"], config.max_train_samples)
    validation = messages(splits["validation"], config.max_eval_samples) if "validation" in splits else None
    return train, validation, encoding


def corpus_texts(train: Any, limit: int = 20_000) -> list[str]:
    """Prompt and answer texts of the first ``limit`` training samples (enough for the BPE merges)."""
    texts = []
    for row in train.select(range(min(limit, len(train))))["messages"]:
        texts.extend(message["content"] for message in row)
    return texts


# ---------------------------------------------------------------------------------------------
# Tokenizer and model


def prepare_tokenizer(config: TrainConfig, train: Any, run_dir: Path) -> tuple[Any, bool]:
    """The run's tokenizer and whether the model behind it is pretrained; saved in ``run_dir/tokenizer``."""
    from alphaspace.train.tokenizer import build_offline_tokenizer, load_tokenizer

    saved = run_dir / TOKENIZER_DIR
    preset = PRESETS.get(config.model)
    pretrained = preset is None or preset.pretrained
    if saved.is_dir():
        return load_tokenizer(saved), pretrained
    if config.tokenizer:
        source = config.tokenizer
    elif preset is None:
        source = config.model  # a Hub id or a checkpoint folder: its own tokenizer
    else:
        source = preset.hub_id  # empty for the random presets: build one from the corpus
    if source:
        tokenizer = load_tokenizer(source)
    else:
        tokenizer = build_offline_tokenizer(corpus_texts(train), vocab_size=config.tokenizer_vocab_size)
    if config.add_semantic_tokens:
        extend_tokenizer(tokenizer)
    check_semantic_tokens(tokenizer, f"tokenizer of {source or 'the corpus'}")
    if tokenizer.pad_token is None:
        tokenizer.pad_token = tokenizer.eos_token
    saved.mkdir(parents=True, exist_ok=True)
    tokenizer.save_pretrained(saved)
    return tokenizer, pretrained


def prepare_model(config: TrainConfig, tokenizer: Any, encoding: str) -> Any:
    import torch
    from transformers import AutoModelForCausalLM

    preset = PRESETS.get(config.model)
    if preset is not None and not preset.pretrained:
        return random_model(preset, tokenizer, config.model_overrides, seed=config.seed)
    source = preset.hub_id if preset is not None else config.model
    if Path(source).is_dir():
        trained_encoding = read_metadata(source).get("encoding")
        if trained_encoding and trained_encoding != encoding:
            raise CheckpointError(
                f"checkpoint {source} was trained on the {trained_encoding!r} encoding, the dataset is {encoding!r}"
            )
    dtype = torch.bfloat16 if config.bf16 else torch.float32
    model = AutoModelForCausalLM.from_pretrained(source, dtype=dtype)
    resize_embeddings(model, tokenizer, pretrained=True)
    return model


def lora_config(config: TrainConfig, model: Any) -> Any:
    """LoRA on the linear layers; the embeddings (with the semantic tokens' new rows) train in full.

    (PEFT's per-row ``trainable_token_indices`` would be leaner, but TRL's fused LM-head loss reads the
    head's weight directly and does not see those rows.)
    """
    from peft import LoraConfig

    tied = bool(model.config.tie_word_embeddings)
    return LoraConfig(
        r=config.lora.r,
        lora_alpha=config.lora.alpha,
        lora_dropout=config.lora.dropout,
        target_modules=config.lora.target_modules,
        modules_to_save=["embed_tokens"] if tied else ["embed_tokens", "lm_head"],
        ensure_weight_tying=tied,
        task_type="CAUSAL_LM",
    )


# ---------------------------------------------------------------------------------------------
# Callbacks: time budget with a time-based schedule, checkpoint metadata, loss curve


class TimeSchedule:
    """Warm-up then cosine decay over the run's time budget, as a learning-rate factor.

    With a time budget the number of steps is not known in advance; following elapsed time, the
    learning rate still reaches its floor exactly when the budget ends. ``clock``: ``wall`` (elapsed
    time) or ``cpu`` (this process's CPU time divided by its torch threads: minutes of the cores it
    uses, the same on an idle machine and on one shared with other work).
    """

    def __init__(self, minutes: float, warmup_ratio: float, clock: str = "wall", floor: float = 0.0) -> None:
        import torch

        self.seconds = minutes * 60.0
        self.warmup_ratio = warmup_ratio
        self.floor = floor
        self.threads = max(1, torch.get_num_threads())
        self.clock = clock
        self.started: float | None = None

    def now(self) -> float:
        return time.process_time() / self.threads if self.clock == "cpu" else time.monotonic()

    def start(self) -> None:
        self.started = self.now()

    def fraction(self) -> float:
        if self.started is None:
            return 0.0
        return min(1.0, (self.now() - self.started) / self.seconds)

    def __call__(self, step: int) -> float:
        done = self.fraction()
        if done < self.warmup_ratio:
            return max(1e-3, done / self.warmup_ratio)
        progress = (done - self.warmup_ratio) / max(1e-9, 1.0 - self.warmup_ratio)
        return self.floor + (1.0 - self.floor) * 0.5 * (1.0 + math.cos(math.pi * progress))


def _callbacks(config: TrainConfig, run_dir: Path, encoding: str, schedule: TimeSchedule | None) -> list[Any]:
    from transformers import TrainerCallback

    class Budget(TrainerCallback):
        stopped = False

        def on_train_begin(self, args, state, control, **kwargs):  # type: ignore[no-untyped-def]
            if schedule is not None:
                schedule.start()

        def on_step_end(self, args, state, control, **kwargs):  # type: ignore[no-untyped-def]
            if schedule is not None and schedule.fraction() >= 1.0:
                Budget.stopped = True
                control.should_training_stop = True
                control.should_save = True

    class RunFolder(TrainerCallback):
        def on_save(self, args, state, control, **kwargs):  # type: ignore[no-untyped-def]
            checkpoint = run_dir / f"checkpoint-{state.global_step}"
            if checkpoint.is_dir():
                write_metadata(checkpoint, encoding, config.model)
            plot_loss(state.log_history, run_dir / "loss.png")

        def on_evaluate(self, args, state, control, **kwargs):  # type: ignore[no-untyped-def]
            plot_loss(state.log_history, run_dir / "loss.png")

    return [Budget(), RunFolder()]


def plot_loss(history: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train = [(h["step"], h["loss"]) for h in history if "loss" in h]
    evals = [(h["step"], h["eval_loss"]) for h in history if "eval_loss" in h]
    if not train and not evals:
        return
    figure, axis = plt.subplots(figsize=(7, 4))
    if train:
        axis.plot(*zip(*train, strict=True), label="train loss")
    if evals:
        axis.plot(*zip(*evals, strict=True), "o-", label="eval loss")
    axis.set_xlabel("step")
    axis.set_ylabel("loss")
    axis.set_yscale("log")
    axis.grid(True, alpha=0.3)
    axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


# ---------------------------------------------------------------------------------------------
# The run


def trainer_class(config: TrainConfig) -> Any:
    """TRL's ``SFTTrainer``; on the CPU with the model's own loss instead of TRL's fused LM head.

    The fused head (per-token log-probabilities in tiles, never the full logits) saves GPU memory with
    its Triton kernel; its torch fallback took ~35% of a CPU training step for our small vocabulary,
    where the full logits are cheap. Everything else (data preparation, assistant masks, collation,
    the loop, checkpoints) stays TRL's.
    """
    from transformers import Trainer
    from trl import SFTTrainer

    if not config.use_cpu:
        return SFTTrainer

    class CpuSFTTrainer(SFTTrainer):
        def compute_loss(self, model, inputs, return_outputs=False, num_items_in_batch=None):  # type: ignore[no-untyped-def]
            if self.aux_loss_enabled:
                return super().compute_loss(model, inputs, return_outputs, num_items_in_batch)
            inputs["use_cache"] = False
            return Trainer.compute_loss(self, model, inputs, return_outputs, num_items_in_batch)

    return CpuSFTTrainer


def sft_arguments(config: TrainConfig, run_dir: Path, has_eval: bool) -> Any:
    from trl import SFTConfig

    evaluate_during = has_eval and config.eval_steps > 0
    return SFTConfig(
        output_dir=str(run_dir),
        max_length=config.max_length,
        assistant_only_loss=not config.train_on_prompt,
        packing=config.packing,
        padding_free=config.padding_free,
        train_sampling_strategy="group_by_length" if config.group_by_length else "random",
        num_train_epochs=config.num_train_epochs,
        max_steps=config.max_steps,
        per_device_train_batch_size=config.per_device_train_batch_size,
        per_device_eval_batch_size=config.per_device_eval_batch_size,
        gradient_accumulation_steps=config.gradient_accumulation_steps,
        learning_rate=config.learning_rate,
        lr_scheduler_type=config.lr_scheduler_type,
        warmup_steps=config.warmup_ratio,  # a float below 1 is a ratio of the total steps
        weight_decay=config.weight_decay,
        max_grad_norm=config.max_grad_norm,
        bf16=config.bf16,
        activation_checkpointing=config.gradient_checkpointing,  # transformers >= 5.23 name
        use_cpu=config.use_cpu,
        logging_steps=config.logging_steps,
        eval_strategy="steps" if evaluate_during else "no",
        eval_steps=config.eval_steps if evaluate_during else None,
        save_strategy="steps",
        save_steps=config.save_steps,
        save_total_limit=config.save_total_limit,
        seed=config.seed,
        report_to=config.report_to,
        dataloader_num_workers=config.dataloader_num_workers,
        include_num_input_tokens_seen="non_padding",
    )


def resume_point(run_dir: Path, resume: bool) -> str | None:
    """The checkpoint a run resumes from (None: it starts afresh); ``CheckpointError`` when
    ``resume`` finds none, or when a fresh start would mix with an earlier run's checkpoints."""
    from transformers.trainer_utils import get_last_checkpoint

    last = get_last_checkpoint(str(run_dir)) if run_dir.is_dir() else None
    if resume and last is None:
        raise CheckpointError(f"nothing to resume: {run_dir} has no checkpoint-N folder")
    if not resume and last is not None:
        raise CheckpointError(f"{run_dir} already holds checkpoints; pass --resume, or choose another output_dir")
    return last


def _same_origin(saved: Any, wanted: str) -> bool:
    """Whether a run folder's recorded origin (a preset, a Hub id or a folder) is ``wanted``."""
    if saved is None:
        return False
    if Path(str(saved)).exists() or Path(wanted).exists():
        return Path(str(saved)).resolve() == Path(wanted).resolve()
    return str(saved) == wanted


def check_resume_origin(run_dir: Path, last: str | None, key: str, origin: str) -> None:
    """Before a resumed run touches its folder: the folder's ``config.yaml`` names the same ``key``
    (the model or checkpoint it started from) as this run does. ``CheckpointError`` otherwise."""
    import yaml

    if last is None:
        return
    saved = run_dir / "config.yaml"
    if not saved.is_file():
        raise CheckpointError(
            f"cannot resume {run_dir}: it holds checkpoints but no config.yaml, so what it was trained from "
            "is unknown; choose another output_dir"
        )
    before = (yaml.safe_load(saved.read_text()) or {}).get(key)
    if not _same_origin(before, origin):
        raise CheckpointError(
            f"cannot resume {run_dir}: it was started from {key} {before}, this run names {origin}; "
            f"pass {key}={before} to continue it, or choose another output_dir"
        )


def check_resume_vocabulary(last: str | None, vocab_size: int, what: str) -> None:
    """The checkpoint a run resumes from has the vocabulary of the model it is loaded into."""
    if last is None:
        return
    saved = json.loads((Path(last) / "config.json").read_text()).get("vocab_size")
    if saved != vocab_size:
        raise CheckpointError(
            f"cannot resume from {last}: its vocabulary has {saved} tokens, {what} has {vocab_size}; "
            "choose another output_dir"
        )


def steps_and_tokens_before(last: str | None) -> tuple[int, int]:
    """The steps and input tokens of the run a checkpoint ends (0, 0 for a fresh start), so that a
    resumed run's speed counts only what it trained itself."""
    state = Path(last) / "trainer_state.json" if last else None
    if state is None or not state.is_file():
        return 0, 0
    values = json.loads(state.read_text())
    return int(values.get("global_step", 0)), int(values.get("num_input_tokens_seen", 0))


def train(config: TrainConfig, resume: bool = False) -> TrainResult:
    """Run SFT as configured; with ``resume``, continue from the run folder's last checkpoint."""
    import torch

    config.check()
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    run_dir = Path(config.output_dir)
    last = resume_point(run_dir, resume)
    check_resume_origin(run_dir, last, "model", config.model)

    train_set, validation, encoding = load_conversations(config)
    run_dir.mkdir(parents=True, exist_ok=True)
    tokenizer, pretrained = prepare_tokenizer(config, train_set, run_dir)
    model = prepare_model(config, tokenizer, encoding)
    check_resume_vocabulary(last, int(model.config.vocab_size), f"the model of {config.model}")
    config.save(run_dir / "config.yaml")

    schedule = (
        TimeSchedule(config.max_minutes, config.warmup_ratio, config.budget_clock) if config.max_minutes else None
    )
    callbacks = _callbacks(config, run_dir, encoding, schedule)
    trainer = trainer_class(config)(
        model=model,
        args=sft_arguments(config, run_dir, validation is not None),
        train_dataset=train_set,
        eval_dataset=validation,
        processing_class=tokenizer,
        peft_config=lora_config(config, model) if config.lora.enabled else None,
        callbacks=callbacks,
    )
    if schedule is not None:
        # Trainer keeps an optimizer and scheduler that exist before train(); ours follows the clock.
        trainer.create_optimizer()
        trainer.lr_scheduler = torch.optim.lr_scheduler.LambdaLR(trainer.optimizer, schedule)
    started, cpu_started = time.monotonic(), time.process_time()
    output = trainer.train(resume_from_checkpoint=last if resume else None)
    seconds, cpu_seconds = time.monotonic() - started, time.process_time() - cpu_started
    steps_before, tokens_before = steps_and_tokens_before(last)
    eval_loss = trainer.evaluate()["eval_loss"] if validation is not None else None

    final = trainer.model
    if config.lora.enabled:
        final.save_pretrained(run_dir / "adapter")
        final = final.merge_and_unload()
    final.save_pretrained(run_dir)
    tokenizer.save_pretrained(run_dir)
    write_metadata(run_dir, encoding, config.model, {"pretrained": pretrained, "lora": config.lora.enabled})
    (run_dir / "log_history.json").write_text(json.dumps(trainer.state.log_history, indent=1))
    plot_loss(trainer.state.log_history, run_dir / "loss.png")
    return TrainResult(
        run_dir=run_dir,
        steps=int(output.global_step),
        seconds=seconds,
        train_tokens=int(trainer.state.num_input_tokens_seen) - tokens_before,
        eval_loss=eval_loss,
        stopped_by_budget=bool(callbacks[0].stopped),
        cpu_seconds=cpu_seconds,
        threads=torch.get_num_threads(),
        resumed_at=steps_before,
    )
