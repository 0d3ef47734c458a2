"""``alphaspace demo``: the main job on a CPU. Generates a small dataset, validates it, prints its
statistics and one sample, and writes a top-down picture of a few of its scenes."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq

from alphaspace.dataset import GenerateConfig, generate, split_files
from alphaspace.plot import save_scenes
from alphaspace.tasks import Task
from alphaspace.validate import validate_path
from alphaspace.world import Scene


def run_demo(
    out: Path, samples: int = 5_000, encoding: str = "compact", seed: int = 0, workers: int | None = None
) -> int:
    out = Path(out)
    data = out / "dataset"
    print(f"[1/3] generating {samples} {encoding} samples into {data}")
    config = GenerateConfig(samples=samples, encoding=encoding, seed=seed, shard_size=max(1, min(5_000, samples // 2)))
    print(generate(config, data, workers=workers, overwrite=True).describe())
    print(f"[2/3] validating {data}")
    report = validate_path(data, workers=workers)
    print(report.describe())
    print("[3/3] drawing test scenes")
    rows = pq.read_table(split_files(data)["test"][0] if split_files(data)["test"] else split_files(data)["train"][0])
    picked = rows.slice(0, 6).to_pylist()
    episodes = [(Scene.from_json(r["scene"]), Task.from_dict(json.loads(r["task"]))) for r in picked]
    picture = save_scenes(episodes, out / "scenes.png")
    sample = picked[0]["Conversation"]
    print(f"wrote {picture}\n\nOne sample.")
    print(f"--- prompt ---\n{sample[0]['content']}\n--- answer ---\n{sample[1]['content']}")
    return 0 if report.ok else 1
