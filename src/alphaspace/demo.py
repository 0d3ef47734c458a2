"""``alphaspace demo``: the main job on a CPU, end to end.

1. generate a compact dataset of place, stack, move, sort and wipe (5% recovery conversations, validated
   row by row) and draw a few of its scenes;
2. train the ``tiny`` model on it (``configs/cpu-tiny.yaml``: a fixed number of steps, 2,100);
3. evaluate the trained model on ``eb-spatial-24``, ``eb-spatial-48`` (EB's four spatial families)
   and ``eb-subset-24`` in the physics simulator, on ``standard-900``, ``spatial-600``,
   ``refuse-300``, ``sort-300`` and ``wipe-300`` with the kinematic judge, and
   on ``disturbed-300`` in the closed loop (kinematic; ``DemoSettings.suites`` and
   ``closed_loop_suites``), and the oracle and random policies on ``eb-spatial-24`` in physics;
4. write the table (``report.md``), every episode (``results.json``), a bar chart beside the published
   EB-Manipulation numbers, and a GIF of one success and one failure.

One seed decides the dataset, the model's initialisation and the data order, and training stops after
a number of steps (not minutes), so two runs with the same seed train the same model on any machine
load. ``eb-spatial-24`` is built like EB-Manipulation's spatial episodes (the subset the paper
evaluated on); it is our own suite in our simulator, not EB-Manipulation.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from alphaspace.dataset import GenerateConfig, generate, split_files
from alphaspace.plot import save_scenes
from alphaspace.tasks import Task
from alphaspace.validate import validate_path
from alphaspace.world import Scene

# What a demo's run folder holds that later commands read (the README's among them).
DATASET_FOLDER = "dataset"
MODEL_FOLDER = "model"
OUTPUTS = (DATASET_FOLDER, MODEL_FOLDER)


@dataclass(frozen=True)
class DemoSettings:
    samples: int = 84_000
    # Equal shares, as in standard-900: the paper's mix gives moves 15% of the samples, and moves are
    # what the tiny model learns last (with the paper's mix: place 300/300, stack 297/300, move 89/300).
    # The shape sorter (``sort``) and the wipe are a fourth and a fifth share.
    mix: tuple[tuple[str, int], ...] = (("place", 1), ("stack", 1), ("move", 1), ("sort", 1), ("wipe", 1))
    # None: the config's step budget (deterministic); steps: another step budget; minutes: a
    # wall-clock budget instead.
    train_steps: int | None = None
    train_minutes: float | None = None
    config: Path | None = None  # default: the packaged configs/cpu-tiny.yaml
    # (suite, judge): physics for the 24-episode suites, the kinematic judge for the large ones.
    suites: tuple[tuple[str, str], ...] = (
        ("eb-spatial-24", "physics"),
        ("eb-spatial-48", "physics"),
        ("standard-900", "kinematic"),
        ("spatial-600", "kinematic"),
        ("eb-subset-24", "physics"),
        ("refuse-300", "kinematic"),  # requests it should refuse (no motion is judged)
        ("sort-300", "kinematic"),
        ("wipe-300", "kinematic"),
    )
    baseline_suite: str = "eb-spatial-24"
    episode_limit: int = 0  # 0: every episode of each suite (tests use a few)
    natural_fraction: float = GenerateConfig.natural_fraction  # the share worded as people write
    refusal_fraction: float = GenerateConfig.refusal_fraction  # the share of requests to refuse
    # The share of recovery conversations (``alphaspace.recovery``), for the closed loop.
    recovery_fraction: float = 0.05
    # (suite, judge) run in the closed loop (``evaluation.closed_loop``), the model asked with its history.
    closed_loop_suites: tuple[tuple[str, str], ...] = (("disturbed-300", "kinematic"),)
    workers: int | None = None
    seed: int = 0


def default_config() -> Path:
    """``configs/cpu-tiny.yaml`` as the package ships it (a checkout's ``configs/`` links there)."""
    from importlib import resources

    path = Path(str(resources.files("alphaspace") / "configs" / "cpu-tiny.yaml"))
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: reinstall alphaspace, or pass --config")
    return path


def _stage(number: int, text: str, started: float) -> None:
    print(f"\n[{number}/4 at {(time.perf_counter() - started) / 60:.1f} min] {text}", flush=True)


def run_demo(out: Path, settings: DemoSettings = DemoSettings()) -> int:
    from alphaspace.evaluation.plots import success_chart
    from alphaspace.evaluation.runner import SUITE_NOTE, evaluate, make_policy, markdown_table, write_results
    from alphaspace.evaluation.suites import LoadedSuite, load_suite
    from alphaspace.policies import ModelPolicy

    started = time.perf_counter()
    out = Path(out)
    data = out / DATASET_FOLDER
    _stage(1, f"generating {settings.samples} compact samples into {data}", started)
    generate_dataset(data, settings)
    first_split = split_files(data)["test"] or split_files(data)["train"]
    picked = [r for r in pq.read_table(first_split[0]).slice(0, 60).to_pylist() if not r.get("refusal")][:6]
    episodes = [(Scene.from_json(r["scene"]), Task.from_dict(json.loads(r["task"]))) for r in picked]
    print(f"scenes: {save_scenes(episodes, out / 'scenes.png')}")

    _stage(2, "training the tiny model", started)
    result = train_model(data, out / MODEL_FOLDER, settings)
    print(result.describe())

    _stage(3, "evaluating in the simulator", started)
    model = ModelPolicy(result.run_dir)
    model.name = "tiny (trained here)"
    results = []

    def suite(name: str) -> LoadedSuite:
        return load_suite(name, settings.episode_limit)

    for name, judge in settings.suites:
        results.append(evaluate(suite(name), model, judge, workers=settings.workers))
    for name, judge in settings.closed_loop_suites:
        results.append(evaluate(suite(name), model, judge, workers=settings.workers, closed_loop=True))
    for policy in ("oracle", "random"):
        results.append(
            evaluate(suite(settings.baseline_suite), make_policy(policy), "physics", workers=settings.workers)
        )

    _stage(4, "writing the report", started)
    path = write_results(results, out)
    chart = success_chart(
        [
            (
                f"{r.policy}\n{r.suite}\n({r.judge}{', closed loop' if r.loop == 'closed' else ''})",
                100 * r.summary()["success_rate"],
            )
            for r in results
        ],
        out / "success.png",
        "Success in our judges (blue; physics or kinematic, as each bar says) "
        "beside published EB-Manipulation numbers (grey)",
    )
    gifs = _episode_gifs(results, out)
    table = markdown_table(results)
    print(table)
    print(f"\n{SUITE_NOTE} The grey bars in {chart.name} are published EB-Manipulation results, not measured here.")
    print(f"wrote {path}, {path.with_name('report.md')}, {chart}" + "".join(f", {g}" for g in gifs))
    print(f"total {(time.perf_counter() - started) / 60:.1f} min")
    return 0


def generate_dataset(data: Path, settings: DemoSettings) -> None:
    """The demo's dataset for ``settings.seed``, validated row by row."""
    config = GenerateConfig(
        samples=settings.samples,
        mix=dict(settings.mix),
        encoding="compact",
        seed=settings.seed,
        natural_fraction=settings.natural_fraction,
        refusal_fraction=settings.refusal_fraction,
        recovery_fraction=settings.recovery_fraction,
    )
    print(generate(config, data, workers=settings.workers, overwrite=True).describe())
    print(validate_path(data, workers=settings.workers).describe(examples=2))


def train_model(data: Path, run_dir: Path, settings: DemoSettings, overrides: Sequence[str] = ()) -> Any:
    """Train the demo's model on ``data`` into ``run_dir`` (replacing a previous one), seeded by
    ``settings.seed``: the config's step budget, or ``settings.train_minutes`` of wall time; then
    ``overrides`` (config ``key=value``)."""
    from alphaspace.train.config import load_config
    from alphaspace.train.sft import train

    if run_dir.exists():
        # A previous demo's model was trained on the dataset just replaced: start over.
        print(f"replacing the previous run's model in {run_dir}")
        shutil.rmtree(run_dir)
    settings_overrides = [f"dataset={data}", f"output_dir={run_dir}", f"seed={settings.seed}"]
    if settings.train_steps is not None:
        settings_overrides.append(f"max_steps={settings.train_steps}")
    if settings.train_minutes is not None:
        settings_overrides += [f"max_minutes={settings.train_minutes}", "budget_clock=wall", "max_steps=-1"]
    return train(load_config(settings.config or default_config(), [*settings_overrides, *overrides]))


def _episode_gifs(results: list[Any], out: Path) -> list[Path]:
    """A GIF of the first success and the first failure with a plan (physics, fixed camera)."""
    from alphaspace.evaluation.suites import load_suite
    from alphaspace.sim.render import render_episode

    written = []
    for want, name in ((True, "success.gif"), (False, "failure.gif")):
        for result in results:
            if result.summary()["impossible_episodes"]:
                continue  # a plan for a request that cannot be done has no task to show it doing
            record = next((e for e in result.episodes if e["success"] == want and e["plan"]), None)
            if record is None:
                continue
            episode = next(e for e in load_suite(result.suite).episodes if e.episode == record["episode"])
            render_episode(episode.scene, episode.task, record["plan"], out / name)
            written.append(out / name)
            break
    return written
