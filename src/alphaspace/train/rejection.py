"""``alphaspace rejection``: rejection sampling, the baseline GRPO is measured against.

From an SFT checkpoint, each prompt of a dataset's train split is answered ``num_generations`` times
by the same sampler GRPO's rollouts use (``rl.GrammarRollout``: the grounded or plain grammar, at the
config's temperature, seeded). Every answer is judged as GRPO's reward judges it
(``rewards.RewardPool``: the kinematic checker, physics for ``physics_fraction``). Of a prompt's
answers that succeed, the ``keep`` with the highest weighted reward (ties: the first sampled) become
training rows: the source row with its answer, plan and reasoning replaced. The result is a dataset
folder that ``alphaspace train model=<checkpoint> dataset=<out>`` fine-tunes on, so best-of-N and
GRPO start from the same checkpoint and the same prompts, and neither sees an oracle plan.

The config is GRPO's (``RLConfig``; ``max_train_samples`` prompts, in the dataset's order) and
``minutes`` stops sampling at a wall-clock budget, after the batch in progress. The folder is written
atomically; an answer whose scoring fails counts as a failure.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from alphaspace import tokens
from alphaspace.errors import ConfigError, DatasetError
from alphaspace.train.config import RLConfig


@dataclass
class RejectionSummary:
    out: Path
    prompts: int = 0  # prompts answered
    sampled: int = 0  # answers sampled
    succeeded: int = 0  # answers the judge passed
    kept: int = 0  # training rows written
    seconds: float = 0.0
    generation_seconds: float = 0.0
    scoring_seconds: float = 0.0
    by_kind: dict[str, list[int]] = field(default_factory=dict)  # kind -> [prompts, prompts with a kept row]

    def describe(self) -> str:
        kinds = ", ".join(f"{k} {kept}/{n}" for k, (n, kept) in sorted(self.by_kind.items()))
        rate = self.sampled / max(self.generation_seconds, 1e-9)
        return (
            f"rejection sampling: {self.kept} rows from {self.prompts} prompts ({kinds}); "
            f"{self.succeeded}/{self.sampled} answers succeeded\n"
            f"  {self.seconds / 60:.1f} min: generation {self.generation_seconds:.0f} s ({rate:.2f} plans/s), "
            f"scoring {self.scoring_seconds:.0f} s -> {self.out}"
        )


def choose(totals: list[float], succeeded: list[bool], keep: int) -> list[int]:
    """The indices of the ``keep`` best successful answers of one prompt, best first (ties: sampled first)."""
    ranked = sorted((k for k in range(len(totals)) if succeeded[k]), key=lambda k: (-totals[k], k))
    return ranked[:keep]


def rejection_sample(
    config: RLConfig, out: Path, keep: int = 1, minutes: float = 0.0, overwrite: bool = False, progress: bool = True
) -> RejectionSummary:
    """Sample, judge and keep as described in the module; returns what was kept."""
    import pyarrow.parquet as pq
    import torch
    from tqdm import tqdm
    from transformers import AutoModelForCausalLM

    from alphaspace.dataset import SCHEMA, read_info, rows_to_table
    from alphaspace.errors import ParseError
    from alphaspace.train.rewards import RewardPool
    from alphaspace.train.rl import GrammarRollout, check_checkpoint, train_split
    from alphaspace.train.tokenizer import load_tokenizer

    config.check()
    if config.grammar == "none":
        raise ConfigError("rejection sampling samples with our decoder: set grammar to grounded or plain")
    if keep < 1:
        raise ConfigError(f"keep must be at least 1, got {keep}")
    out = Path(out)
    if out.exists() and not overwrite:
        raise DatasetError(f"{out} already exists; pass --overwrite to replace it")
    checkpoint = Path(config.checkpoint)
    encoding = check_checkpoint(checkpoint)
    source = Path(config.dataset)
    train = train_split(config, encoding)
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    tokenizer = load_tokenizer(checkpoint)
    model = AutoModelForCausalLM.from_pretrained(checkpoint, dtype=torch.float32)
    rollout = GrammarRollout(config, tokenizer)
    pool = RewardPool(config.reward_workers, config.reward_timeout, config.physics_fraction, config.seed)
    weights = config.rewards
    group = config.num_generations
    per_batch = max(1, config.per_device_train_batch_size // group)  # prompts per decoded batch

    summary = RejectionSummary(out)
    started = time.monotonic()
    temporary = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(temporary, ignore_errors=True)
    (temporary / "data").mkdir(parents=True)
    writer = pq.ParquetWriter(temporary / "data" / "train-00000.parquet", SCHEMA, compression="zstd")
    bar = tqdm(total=len(train), unit="prompt", desc="rejection", disable=not progress)
    try:
        for start in range(0, len(train), per_batch):
            if minutes and time.monotonic() - started >= minutes * 60:
                break
            rows = [train[k] for k in range(start, min(start + per_batch, len(train)))]
            texts = [row["Conversation"][0]["content"] for row in rows for _ in range(group)]
            _, completions, _ = rollout.sample(model, texts)
            answers = [rollout.prefill + tokenizer.decode(ids, skip_special_tokens=True) for ids in completions]
            episodes = [(row["scene"], row["task"]) for row in rows for _ in range(group)]
            scored = pool.score([(*episode, answer) for episode, answer in zip(episodes, answers, strict=True)])
            kept_rows = []
            for r, row in enumerate(rows):
                mine = scored[r * group : (r + 1) * group]
                totals = [sum(weights[t] * s.terms[t] for t in weights) for s in mine]
                passed = [s.terms["success"] == 1.0 for s in mine]
                summary.sampled += group
                summary.succeeded += sum(passed)
                chosen = choose(totals, passed, keep)
                counts = summary.by_kind.setdefault(row["task_kind"], [0, 0])
                counts[0] += 1
                counts[1] += bool(chosen)
                for k in chosen:
                    try:
                        plan = tokens.parse_answer(answers[r * group + k])
                    except ParseError:  # a passing answer always parses; a judge that says otherwise is wrong
                        continue
                    kept_rows.append(_with_answer(row, plan))
            summary.prompts += len(rows)
            summary.kept += len(kept_rows)
            bar.update(len(rows))
            bar.set_postfix(kept=summary.kept)
            if kept_rows:
                writer.write_table(rows_to_table(kept_rows))
        writer.close()
        bar.close()
        summary.seconds = time.monotonic() - started
        summary.generation_seconds = rollout.seconds
        summary.scoring_seconds = pool.stats.seconds
        record = {
            "checkpoint": str(checkpoint),
            "dataset": str(source),
            "keep": keep,
            "minutes": minutes,
            "settings": config.to_dict(),
            "summary": {k: v for k, v in asdict(summary).items() if k != "out"},
        }
        written = {"config": read_info(source).get("config", {}), "stats": {"samples": summary.kept}}
        written |= {"rejection": record, "format_version": tokens.FORMAT_VERSION}
        (temporary / "dataset_info.json").write_text(json.dumps(written, indent=2))
        (temporary / "README.md").write_text(_card(summary, checkpoint, source))
        if out.exists():  # --overwrite: the old folder stays until the new one is in place
            trash = out.parent / f".{out.name}.old-{os.getpid()}"
            os.replace(out, trash)
            os.replace(temporary, out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(temporary, out)
    except BaseException:
        writer.close()
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    finally:
        pool.close()
    return summary


def _with_answer(row: dict[str, Any], plan: Any) -> dict[str, Any]:
    """A source row with the sampled plan as its answer (the prompt, scene and task unchanged)."""
    conversation = [row["Conversation"][0], {"role": "assistant", "content": tokens.encode_answer(plan)}]
    return row | {"Conversation": conversation, "Thinking": plan.reasoning, "solution": plan.to_lists()}


def _card(summary: RejectionSummary, checkpoint: Path, source: Path) -> str:
    return (
        "# Rejection-sampled plans\n\n"
        f"The successful answers of `{checkpoint}` to the first {summary.prompts} prompts of `{source}`'s train "
        f"split, judged by the kinematic checker (and physics for a share): {summary.kept} rows, "
        f"{summary.succeeded} of {summary.sampled} answers passed. Written by `alphaspace rejection`; the "
        "columns are those of `alphaspace generate`, with `Conversation`, `Thinking` and `solution` from "
        "the sampled answer.\n"
    )
