"""Training throughput: our SFT (TRL ``SFTTrainer`` as ``alphaspace train`` configures it) against a
plain Hugging Face ``Trainer`` on the same data, model and hyperparameters, in the same process.

    .venv/bin/python bench/bench_train.py --dataset data/compact [--steps 30] [--runs 3]

Tokens/s counts the non-padding tokens of the batches trained after the warm-up steps; peak memory
is the process's resident set sampled during each run, above what it held before the run. Prints a
Markdown table.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from alphaspace.runtime import configure_process

configure_process()  # passive OpenMP waiting before torch loads (alphaspace.runtime)
import torch

from alphaspace.train.config import load_config
from alphaspace.train.model import PRESETS, random_model
from alphaspace.train.sft import load_conversations, prepare_tokenizer, sft_arguments, trainer_class

WARMUP_STEPS = 3


class PeakMemory:
    """Samples this process's RSS every 20 ms while active."""

    def __init__(self) -> None:
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @staticmethod
    def rss() -> int:
        with open("/proc/self/statm") as handle:
            return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self.rss())
            time.sleep(0.02)

    def __enter__(self) -> PeakMemory:
        self.before = self.rss()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def _timing_callback() -> Any:
    from transformers import TrainerCallback

    class Timing(TrainerCallback):
        def __init__(self) -> None:
            self.marks: list[tuple[float, float, int]] = []

        def on_step_end(self, args, state, control, **kwargs):  # type: ignore[no-untyped-def]
            self.marks.append((time.perf_counter(), time.process_time(), int(state.num_input_tokens_seen)))

        def tokens_per_second(self) -> tuple[float, float]:
            """(tokens per wall second, tokens per CPU second of the process)."""
            (wall0, cpu0, first), (wall1, cpu1, last) = self.marks[WARMUP_STEPS - 1], self.marks[-1]
            return (last - first) / (wall1 - wall0), (last - first) / (cpu1 - cpu0)

    return Timing()


def _plain_trainer(config: Any, model: Any, tokenizer: Any, train: Any, out: Path, callback: Any) -> Any:
    """The baseline: the same conversations through the chat template, labels masked outside the
    assistant span, padded batches, ``transformers.Trainer``."""
    from transformers import DataCollatorForSeq2Seq, Trainer, TrainingArguments

    def encode(row: dict[str, Any]) -> dict[str, Any]:
        encoded = tokenizer.apply_chat_template(
            row["messages"], tokenize=True, return_dict=True, return_assistant_tokens_mask=True
        )
        ids = encoded["input_ids"][: config.max_length]
        mask = encoded["assistant_masks"][: config.max_length]
        return {"input_ids": ids, "labels": [t if m else -100 for t, m in zip(ids, mask, strict=True)]}

    data = train.map(encode, remove_columns=train.column_names)
    arguments = TrainingArguments(
        output_dir=str(out),
        per_device_train_batch_size=config.per_device_train_batch_size,
        learning_rate=config.learning_rate,
        lr_scheduler_type=config.lr_scheduler_type,
        warmup_steps=config.warmup_ratio,
        max_steps=config.max_steps,
        use_cpu=True,
        bf16=False,
        logging_steps=1000,
        save_strategy="no",
        report_to="none",
        seed=config.seed,
        include_num_input_tokens_seen="non_padding",
        disable_tqdm=True,
    )
    collator = DataCollatorForSeq2Seq(tokenizer, padding=True, label_pad_token_id=-100)
    return Trainer(model=model, args=arguments, train_dataset=data, data_collator=collator, callbacks=[callback])


def _ours(config: Any, model: Any, tokenizer: Any, train: Any, out: Path, callback: Any) -> Any:
    arguments = sft_arguments(config, out, has_eval=False)
    arguments.save_strategy = "no"
    arguments.logging_steps = 1000
    arguments.disable_tqdm = True
    return trainer_class(config)(
        model=model, args=arguments, train_dataset=train, processing_class=tokenizer, callbacks=[callback]
    )


def measure(kind: str, config: Any, tokenizer: Any, train: Any, out: Path) -> tuple[float, float, int]:
    model = random_model(PRESETS[config.model], tokenizer, config.model_overrides, seed=config.seed)
    callback = _timing_callback()
    build = _plain_trainer if kind == "trainer" else _ours
    trainer = build(config, model, tokenizer, train, out, callback)
    with PeakMemory() as memory:
        trainer.train()
    wall, cpu = callback.tokens_per_second()
    return wall, cpu, memory.peak - memory.before


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/cpu-tiny.yaml")
    parser.add_argument("--dataset", default="data/compact")
    parser.add_argument("--steps", type=int, default=30, help="training steps per run (3 of them warm-up)")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--samples", type=int, default=4000, help="training samples to draw batches from")
    parser.add_argument("--packing", action="store_true", help="also measure our SFT with packed batches")
    args = parser.parse_args()

    overrides = [
        f"dataset={args.dataset}",
        f"max_steps={args.steps}",
        f"max_train_samples={args.samples}",
        "max_minutes=0",
    ]
    config = load_config(args.config, overrides)
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    train, _, _ = load_conversations(config)
    kinds = ["trainer", "sft"] + (["sft-packed"] if args.packing else [])
    results: dict[str, list[tuple[float, float, int]]] = {kind: [] for kind in kinds}
    with tempfile.TemporaryDirectory() as scratch:
        tokenizer, _ = prepare_tokenizer(config, train, Path(scratch))
        for run in range(args.runs):
            for kind in kinds if run % 2 == 0 else reversed(kinds):  # alternate the order against drift
                kind_config = load_config(args.config, [*overrides, f"packing={kind == 'sft-packed'}"])
                speed, cpu_speed, peak = measure(kind, kind_config, tokenizer, train, Path(scratch) / f"{kind}-{run}")
                results[kind].append((speed, cpu_speed, peak))
                print(
                    f"run {run + 1}: {kind:10s} {speed:8.0f} tokens/s, {cpu_speed:8.0f} tokens per CPU-second, "
                    f"peak +{peak / 2**20:.0f} MiB",
                    flush=True,
                )

    baseline = statistics.median(s for s, _, _ in results["trainer"])
    cpu_baseline = statistics.median(c for _, c, _ in results["trainer"])
    print(
        f"\nMachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
        f"{torch.get_num_threads()} threads; model {config.model} {config.model_overrides or ''}; "
        f"batch {config.per_device_train_batch_size}; {args.steps} steps ({WARMUP_STEPS} warm-up) x {args.runs} runs\n"
    )
    print(
        "| trainer | tokens/s (median) | runs | vs plain Trainer | tokens per CPU-second (median) | vs plain Trainer "
        "| peak memory (median) |"
    )
    print("|---|---|---|---|---|---|---|")
    for kind, values in results.items():
        speed = statistics.median(s for s, _, _ in values)
        cpu_speed = statistics.median(c for _, c, _ in values)
        peak = statistics.median(p for _, _, p in values)
        runs = ", ".join(f"{s:.0f}" for s, _, _ in values)
        print(
            f"| {kind} | {speed:.0f} | {runs} | {speed / baseline:.2f}x | {cpu_speed:.0f} | "
            f"{cpu_speed / cpu_baseline:.2f}x | {peak / 2**20:.0f} MiB |"
        )


if __name__ == "__main__":
    main()
