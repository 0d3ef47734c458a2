"""The demo's result over several seeds: min / median / max, never one lucky run.

For each seed this runs what ``alphaspace demo --seed S`` runs (the same dataset, the same step
budget, the same model), then evaluates the model on every suite in physics with grounded decoding,
and again with the grammar only (``--plain-judge``, kinematic by default: the cheaper judge, for the
figures reported beside). A seed whose results are already in the run folder is not run again.

    python bench/bench_demo_seeds.py --seeds 0 1 2      # ~1 hour a seed on 2 cores (16 min training)
    python bench/bench_demo_seeds.py --seeds 0 --samples 600 --steps 20 --episodes 4   # a smoke run

Writes ``OUT/seed-S/results.json`` per seed and ``OUT/summary.json`` / ``OUT/summary.md`` /
``OUT/success.png`` (the minimum over the seeds beside the published EB-Manipulation numbers).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

SUITES = ("eb-spatial-24", "standard-900", "spatial-600", "paraphrase-900", "hard", "unique")


def run_seed(seed: int, out: Path, args: argparse.Namespace) -> dict[str, Any]:
    from alphaspace.bench.runner import evaluate
    from alphaspace.demo import DemoSettings, generate_dataset, limited_suite, train_model
    from alphaspace.policies import ModelPolicy

    folder = out / f"seed-{seed}"
    saved = folder / "results.json"
    if saved.is_file():
        print(f"seed {seed}: results already in {saved}")
        return json.loads(saved.read_text())
    settings = DemoSettings(samples=args.samples, seed=seed, workers=args.workers)
    started = time.perf_counter()
    generate_dataset(folder / "dataset", settings)
    overrides = [] if args.steps is None else [f"max_steps={args.steps}"]
    result = train_model(folder / "dataset", folder / "model", settings, overrides)
    trained = time.perf_counter() - started
    record: dict[str, Any] = {
        "seed": seed,
        "steps": result.steps,
        "eval_loss": result.eval_loss,
        "train_minutes": result.seconds / 60,
        "suites": {},
    }
    for grounded, judge, label in ((True, "physics", "grounded"), (False, args.plain_judge, "grammar only")):
        policy = ModelPolicy(result.run_dir, grounded=grounded)
        for name in args.suites:
            evaluated = evaluate(limited_suite(name, args.episodes), policy, judge, workers=args.workers)
            summary = evaluated.summary()
            entry = record["suites"].setdefault(name, {})
            entry[label] = {
                "judge": judge,
                "successes": summary["successes"],
                "episodes": summary["episodes"],
                "by_kind": {k: v["successes"] for k, v in summary["by_kind"].items()},
            }
            print(f"seed {seed} {name} {label}: {summary['successes']}/{summary['episodes']}", flush=True)
    record["minutes"] = (time.perf_counter() - started) / 60
    record["train_and_data_minutes"] = trained / 60
    folder.mkdir(parents=True, exist_ok=True)
    temporary = folder / ".results.json.partial"
    temporary.write_text(json.dumps(record, indent=1))
    temporary.replace(saved)
    return record


def summarise(records: list[dict[str, Any]]) -> tuple[dict[str, Any], str]:
    """Per suite and decoding: the success rate's min / median / max over the seeds."""
    table: dict[str, Any] = {}
    lines = [
        f"Seeds {', '.join(str(r['seed']) for r in records)}; steps {', '.join(str(r['steps']) for r in records)}.",
        "",
        "| suite | episodes | grounded min | median | max | grammar only min | median | max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in records[0]["suites"]:
        row = {}
        cells = []
        episodes = records[0]["suites"][name]["grounded"]["episodes"]
        for label in ("grounded", "grammar only"):
            rates = [100 * r["suites"][name][label]["successes"] / max(1, episodes) for r in records]
            row[label] = {"min": min(rates), "median": statistics.median(rates), "max": max(rates), "all": rates}
            cells += [f"{min(rates):.1f}%", f"{statistics.median(rates):.1f}%", f"{max(rates):.1f}%"]
        table[name] = row
        lines.append(f"| {name} | {episodes} | " + " | ".join(cells) + " |")
    judges = {r["suites"][n]["grammar only"]["judge"] for r in records for n in r["suites"]}
    lines.append("")
    lines.append(f"Grounded decoding judged in physics; grammar only judged by: {', '.join(sorted(judges))}.")
    return table, "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=Path("runs/demo-seeds"))
    parser.add_argument("--samples", type=int, default=62_000, help="the demo's dataset size")
    parser.add_argument("--steps", type=int, help="override the config's step budget (smoke runs)")
    parser.add_argument("--episodes", type=int, default=0, help="only the first N episodes of each suite")
    parser.add_argument("--suites", nargs="+", default=list(SUITES))
    parser.add_argument("--plain-judge", choices=("physics", "kinematic"), default="kinematic")
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    records = [run_seed(seed, args.out, args) for seed in args.seeds]
    table, text = summarise(records)
    (args.out / "summary.json").write_text(json.dumps({"records": records, "table": table}, indent=1))
    (args.out / "summary.md").write_text(text + "\n")
    from alphaspace.bench.plots import success_chart

    bars = [(f"tiny, min of {len(records)}\n{name}", row["grounded"]["min"]) for name, row in table.items()]
    chart = success_chart(bars, args.out / "success.png", "The demo's model over seeds (minimum, grounded, physics)")
    print(text)
    print(f"wrote {args.out / 'summary.md'}, {chart}")


if __name__ == "__main__":
    main()
