"""One SHA-256 per suite over a checkpoint's answer texts, in order, and each suite's plans/s: a
change to decoding that keeps every answer keeps every digest.

    .venv/bin/python bench/answer_digest.py --checkpoint runs/demo/model \
        [--suites eb-spatial-24 spatial-600 standard-900] [--threads 1] [--out digests.json]

The policy is asked as ``alphaspace eval --policy model`` asks it (``evaluation.runner.evaluate``):
grounded constrained decoding, batches of 32, the scene a suite's observation noise shows where it
has any. Run it on two versions of the code and compare the JSON files' ``digests`` (the timings
differ from run to run).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

from alphaspace.runtime import configure_process

configure_process()  # passive OpenMP waiting before torch loads (alphaspace.runtime)
import torch

from alphaspace.evaluation.suites import load_suite
from alphaspace.policies import ModelPolicy

SUITES = ("eb-spatial-24", "spatial-600", "standard-900")


def asked_episodes(suite) -> list:
    """The requests ``evaluate`` sends the policy: each episode, or its scene as the noise shows it."""
    asked = []
    for k, episode in enumerate(suite.episodes):
        setting = suite.disturbance(k)
        drawn = setting.draw(episode.seed) if setting is not None and setting.active else None
        asked.append(episode if drawn is None else (drawn.first_view(episode.scene), episode.task))
    return asked


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--suites", nargs="+", default=list(SUITES))
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--out", type=Path, help="also write the digests and timings here as JSON")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    policy = ModelPolicy(args.checkpoint)
    digests: dict[str, str] = {}
    plans_per_second: dict[str, float] = {}
    for name in args.suites:
        asked = asked_episodes(load_suite(name))
        digest = hashlib.sha256()
        started = time.perf_counter()
        for start in range(0, len(asked), args.batch_size):
            for answer in policy.answer_batch(asked[start : start + args.batch_size]):
                digest.update(answer.encode())
                digest.update(b"\0")  # answers are separated, so a shifted boundary changes the digest
        plans_per_second[name] = len(asked) / (time.perf_counter() - started)
        digests[name] = digest.hexdigest()
        print(f"{name}: {len(asked)} answers, sha256 {digests[name]}, {plans_per_second[name]:.1f} plans/s")
    if args.out:
        args.out.write_text(json.dumps({"digests": digests, "plans_per_second": plans_per_second}, indent=2) + "\n")


if __name__ == "__main__":
    main()
