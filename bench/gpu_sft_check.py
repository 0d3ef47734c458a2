"""A few bf16 SFT steps of the paper's model architecture on one GPU: tokens/s and peak memory.

    .venv/bin/python bench/gpu_sft_check.py [--steps 6] [--batch 16] [--length 4096]
    .venv/bin/python bench/gpu_sft_check.py --smoke      # the same code path, tiny, on the CPU

The model is DeepSeek-R1-Distill-Qwen-1.5B's architecture (Qwen2, hidden 1536, 28 layers, 12 heads,
2 key/value heads, MLP 8960, 151,936 tokens plus the semantic vocabulary) with random weights, so
nothing is downloaded; the trainer arguments are those of configs/paper-1.5b.yaml. Sequences are
full 4096-token rows. When a batch does not fit, it halves the per-device batch (accumulating
gradients to keep 16 samples a step) and says so. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from alphaspace.runtime import configure_process

configure_process()  # passive OpenMP waiting before torch loads (alphaspace.runtime)
import torch

from alphaspace.tokens import SEMANTIC_TOKENS
from alphaspace.train.config import load_config
from alphaspace.train.sft import sft_arguments

PAPER_ARCHITECTURE = {
    "hidden_size": 1536,
    "intermediate_size": 8960,
    "num_hidden_layers": 28,
    "num_attention_heads": 12,
    "num_key_value_heads": 2,
    "max_position_embeddings": 131072,
    "rope_theta": 10000.0,
    "rms_norm_eps": 1e-6,
    "tie_word_embeddings": False,
    "vocab_size": 151936 + len(SEMANTIC_TOKENS),
}
SMOKE_ARCHITECTURE = {
    **PAPER_ARCHITECTURE,
    "hidden_size": 64,
    "intermediate_size": 128,
    "num_hidden_layers": 2,
    "num_attention_heads": 4,
    "num_key_value_heads": 2,
    "vocab_size": 2048,
}


def run(steps: int, batch: int, accumulate: int, length: int, smoke: bool) -> dict:
    from datasets import Dataset
    from transformers import Qwen2Config, Qwen2ForCausalLM, TrainerCallback
    from trl import SFTTrainer

    from alphaspace.train.tokenizer import build_offline_tokenizer

    architecture = SMOKE_ARCHITECTURE if smoke else PAPER_ARCHITECTURE
    tokenizer = build_offline_tokenizer(["Step 1: [0, 0]"], vocab_size=300)  # pad/end tokens only; ids are random
    config = Qwen2Config(**architecture, pad_token_id=tokenizer.pad_token_id, eos_token_id=tokenizer.eos_token_id)
    dtype = torch.float32 if smoke else torch.bfloat16
    torch.manual_seed(0)
    model = Qwen2ForCausalLM(config).to(dtype)
    generator = torch.Generator().manual_seed(0)
    rows = steps * batch * accumulate
    ids = torch.randint(len(tokenizer), architecture["vocab_size"], (rows, length), generator=generator)
    data = Dataset.from_dict({"input_ids": ids.tolist()})

    train_config = load_config(Path(__file__).resolve().parent.parent / "configs" / "paper-1.5b.yaml")
    overrides = {"per_device_train_batch_size": batch, "gradient_accumulation_steps": accumulate, "max_length": length}
    for key, value in overrides.items():
        setattr(train_config, key, value)
    if smoke:
        train_config.bf16, train_config.use_cpu, train_config.gradient_checkpointing = False, True, False
    marks: list[tuple[float, int]] = []

    class Timing(TrainerCallback):
        def on_step_end(self, args, state, control, **kwargs):  # type: ignore[no-untyped-def]
            if torch.cuda.is_available():
                torch.cuda.synchronize()
            marks.append((time.perf_counter(), int(state.num_input_tokens_seen)))

    with tempfile.TemporaryDirectory() as scratch:
        arguments = sft_arguments(train_config, Path(scratch), has_eval=False)
        arguments.max_steps, arguments.save_strategy, arguments.logging_steps = steps, "no", 1
        arguments.assistant_only_loss = False
        arguments.dataloader_num_workers = 0
        trainer = SFTTrainer(
            model=model, args=arguments, train_dataset=data, processing_class=tokenizer, callbacks=[Timing()]
        )
        if torch.cuda.is_available():
            torch.cuda.reset_peak_memory_stats()
        trainer.train()
    (start, first), (end, last) = marks[0], marks[-1]  # the first step (compilation, allocation) is left out
    losses = [h["loss"] for h in trainer.state.log_history if "loss" in h]
    return {
        "device": torch.cuda.get_device_name() if torch.cuda.is_available() else "cpu",
        "parameters": sum(p.numel() for p in model.parameters()),
        "per_device_batch": batch,
        "gradient_accumulation": accumulate,
        "sequence_length": length,
        "steps": steps,
        "tokens_per_s": (last - first) / (end - start) if len(marks) > 1 else None,
        "peak_memory_gib": torch.cuda.max_memory_allocated() / 2**30 if torch.cuda.is_available() else None,
        "losses": losses,
        "bf16": bool(arguments.bf16),
        "gradient_checkpointing": bool(train_config.gradient_checkpointing),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--batch", type=int, default=16, help="samples per step (per device)")
    parser.add_argument("--length", type=int, default=4096)
    parser.add_argument("--smoke", action="store_true", help="a tiny model on the CPU, to check the code path")
    args = parser.parse_args()
    if args.smoke:
        args.steps, args.batch, args.length = 3, 2, 128
    elif not torch.cuda.is_available():
        raise SystemExit("no GPU visible; run with --smoke to check the code path on the CPU")
    batch, accumulate = args.batch, 1
    while True:
        try:
            result = run(args.steps, batch, accumulate, args.length, args.smoke)
            break
        except torch.OutOfMemoryError:
            if batch == 1:
                raise
            batch, accumulate = batch // 2, accumulate * 2
            torch.cuda.empty_cache()
            print(f"out of memory; retrying with per-device batch {batch} x {accumulate} accumulation", flush=True)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
