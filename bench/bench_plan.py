"""Planning with a trained checkpoint: latency at batch 1, plans/s at batch 32, accuracy on held-out
samples (grounded decoding, and the plain grammar: what the model writes on its own), and the raw
parse rate without constrained decoding.

    .venv/bin/python bench/bench_plan.py --checkpoint runs/cpu-tiny --dataset data/compact \
        [--latency 50] [--throughput 256] [--accuracy 1000] [--raw 200] [--runs 3]

Episodes come from the dataset's test split (never trained on). Latency is per plan, end to end:
prompt encoding, decoding, parsing. The baseline, in the same process, is Hugging Face ``generate``
with the same grammar as a logits processor. Prints Markdown; ``--json`` also writes the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

from alphaspace.runtime import configure_process

configure_process()  # passive OpenMP waiting before torch loads (alphaspace.runtime)
import torch

from alphaspace.policies import ModelPolicy
from alphaspace.tokens import parse_answer
from alphaspace.train.evaluate import held_out_samples, plan_accuracy


def latencies(policy: ModelPolicy, episodes: list, warmup: int = 3) -> list[float]:
    for scene, task in episodes[:warmup]:
        policy.plan(scene, task)
    times = []
    for scene, task in episodes:
        started = time.perf_counter()
        policy.plan(scene, task)
        times.append(time.perf_counter() - started)
    return times


def throughput(policy: ModelPolicy, episodes: list) -> float:
    started = time.perf_counter()
    policy.plan_batch(episodes)
    return len(episodes) / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="runs/cpu-tiny")
    parser.add_argument("--dataset", default="data/compact")
    parser.add_argument("--latency", type=int, default=50, help="plans timed one at a time")
    parser.add_argument("--throughput", type=int, default=256, help="plans timed at batch 32")
    parser.add_argument("--accuracy", type=int, default=1000, help="held-out samples scored (0: skip)")
    parser.add_argument("--raw", type=int, default=200, help="samples decoded without the grammar (0: skip)")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--json", type=Path, help="also write the results here")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    needed = max(args.latency, args.throughput, args.accuracy, args.raw)
    samples = held_out_samples(args.dataset, "test", needed)
    episodes = [(s["scene"], s["task"]) for s in samples]
    fast = ModelPolicy(args.checkpoint, batch_size=32)
    hf = ModelPolicy(args.checkpoint, batch_size=32, backend="generate")
    results: dict = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"torch {torch.__version__}, {torch.get_num_threads()} threads",
        "checkpoint": str(args.checkpoint),
    }

    runs: dict[str, list[float]] = {"fast": [], "generate": []}
    for run in range(args.runs):
        for name, policy in (("fast", fast), ("generate", hf)) if run % 2 == 0 else (("generate", hf), ("fast", fast)):
            runs[name].append(statistics.median(latencies(policy, episodes[: args.latency])))
    results["latency_ms_batch1"] = {name: 1000 * statistics.median(v) for name, v in runs.items()}
    results["latency_runs_ms"] = {name: [round(1000 * x, 1) for x in v] for name, v in runs.items()}

    per_second: dict[str, list[float]] = {"fast": [], "generate": []}
    for _ in range(args.runs):
        for name, policy in (("fast", fast), ("generate", hf)):
            per_second[name].append(throughput(policy, episodes[: args.throughput]))
    results["plans_per_s_batch32"] = {name: statistics.median(v) for name, v in per_second.items()}

    if args.accuracy:
        accuracy = plan_accuracy(fast, samples[: args.accuracy])
        results["accuracy"] = accuracy.to_dict()
        fast.grounded = False
        results["accuracy_ungrounded"] = plan_accuracy(fast, samples[: args.accuracy]).to_dict()
        fast.grounded = True
    if args.raw:
        raw = ModelPolicy(args.checkpoint, constrained=False, batch_size=32)
        answers = raw.answer_batch(episodes[: args.raw])
        parsed = 0
        for answer in answers:
            try:
                parse_answer(answer)
                parsed += 1
            except ValueError:
                pass
        results["raw_parse_rate"] = parsed / len(answers)

    print(f"Machine: {results['machine']}; checkpoint {args.checkpoint}; {args.runs} runs, medians\n")
    print("| measure | ours (fast decoder) | HF generate + same grammar | ratio |")
    print("|---|---|---|---|")
    lat = results["latency_ms_batch1"]
    print(
        f"| latency per plan, batch 1, constrained | {lat['fast']:.1f} ms | {lat['generate']:.1f} ms | "
        f"{lat['generate'] / lat['fast']:.1f}x |"
    )
    pps = results["plans_per_s_batch32"]
    print(
        f"| plans/s, batch 32, constrained | {pps['fast']:.1f} | {pps['generate']:.1f} | "
        f"{pps['fast'] / pps['generate']:.1f}x |"
    )
    for key, label in (("accuracy", "grounded decoding"), ("accuracy_ungrounded", "the grammar only")):
        if key not in results:
            continue
        acc = results[key]
        fields = ", ".join(f"{k} {v:.1%}" for k, v in acc["fields"].items())
        kinds = ", ".join(f"{k} {v:.1%}" for k, v in acc["exact_by_kind"].items())
        print(
            f"\nAccuracy on {acc['samples']} held-out samples ({label}): exact plans {acc['exact_plan']:.1%} "
            f"({kinds}); per field: {fields}"
        )
    if "raw_parse_rate" in results:
        print(f"Raw parse rate without the grammar ({args.raw} samples): {results['raw_parse_rate']:.1%}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
