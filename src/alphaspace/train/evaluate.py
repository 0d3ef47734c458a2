"""Plan accuracy of a policy on held-out samples: exact plans and per-field accuracy.

A field is one of the seven action values (x, y, z, roll, pitch, yaw, gripper) over every step of the
expected plans;
an answer that does not parse counts as wrong in every field.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from alphaspace.errors import ParseError
from alphaspace.tasks import Task
from alphaspace.tokens import parse_answer
from alphaspace.world import Scene

FIELDS = ("x", "y", "z", "roll", "pitch", "yaw", "gripper")


@dataclass
class Accuracy:
    samples: int = 0
    steps: int = 0  # the expected plans' steps, over which each field is counted
    exact: int = 0
    parsed: int = 0
    field_correct: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FIELDS, 0))
    by_kind: dict[str, list[int]] = field(default_factory=dict)  # kind -> [exact, samples]
    seconds: float = 0.0

    def add(self, kind: str, expected: list[list[int]], answer: str) -> None:
        self.samples += 1
        self.steps += len(expected)
        counts = self.by_kind.setdefault(kind, [0, 0])
        counts[1] += 1
        try:
            got = parse_answer(answer).to_lists()
        except ParseError:
            return
        self.parsed += 1
        for column, name in enumerate(FIELDS):
            self.field_correct[name] += sum(
                1 for step, want in zip(got, expected, strict=False) if step[column] == want[column]
            )
        if got == expected:
            self.exact += 1
            counts[0] += 1

    def to_dict(self) -> dict[str, Any]:
        cells = max(1, self.steps)
        return {
            "samples": self.samples,
            "exact_plan": self.exact / max(1, self.samples),
            "parsed": self.parsed / max(1, self.samples),
            "fields": {name: count / cells for name, count in self.field_correct.items()},
            "exact_by_kind": {kind: exact / total for kind, (exact, total) in sorted(self.by_kind.items())},
            "seconds": self.seconds,
        }

    def describe(self) -> str:
        data = self.to_dict()
        fields = ", ".join(f"{name} {value:.1%}" for name, value in data["fields"].items())
        kinds = ", ".join(f"{kind} {value:.1%}" for kind, value in data["exact_by_kind"].items())
        return (
            f"{self.samples} samples: exact plans {data['exact_plan']:.1%} ({kinds}); parsed {data['parsed']:.1%}\n"
            f"per field: {fields}\n{self.seconds:.1f} s ({self.samples / max(self.seconds, 1e-9):.1f} plans/s)"
        )


def held_out_samples(dataset: Path | str, split: str = "test", limit: int = 1000) -> list[dict[str, Any]]:
    """Rows of a dataset split with their scene, task and expected plan."""
    from alphaspace.dataset import load

    rows = load(Path(dataset))[split]
    samples = []
    for row in rows:
        if len(samples) >= limit:
            break
        if row.get("refusal"):
            continue  # the plan accuracy: refusals are measured on the refuse-300 suite
        scene = Scene.from_json(row["scene"])
        samples.append(
            {
                "scene": scene,
                "task": Task.from_dict(json.loads(row["task"])),
                "solution": [list(step) for step in row["solution"]],
                "kind": row["task_kind"],
            }
        )
    return samples


def plan_accuracy(policy: Any, samples: Sequence[dict[str, Any]], progress: bool = True) -> Accuracy:
    """Score ``policy.answer_batch`` on ``samples`` (from ``held_out_samples``)."""
    from tqdm import tqdm

    accuracy = Accuracy()
    batch = getattr(policy, "batch_size", 32)
    started = time.perf_counter()
    bar = tqdm(total=len(samples), unit="plan", desc="evaluate", disable=not progress)
    for start in range(0, len(samples), batch):
        chunk = samples[start : start + batch]
        answers = policy.answer_batch([(s["scene"], s["task"]) for s in chunk])
        for sample, answer in zip(chunk, answers, strict=True):
            accuracy.add(sample["kind"], sample["solution"], answer)
        bar.update(len(chunk))
    bar.close()
    accuracy.seconds = time.perf_counter() - started
    return accuracy
