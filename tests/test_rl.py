"""``alphaspace rl``: the smoke run end to end, bad settings refused before the first step, a crashing
reward worker that does not stop training, and the loss mask over our rollouts."""

from __future__ import annotations

import json
import os
import shutil

import pytest

from alphaspace.cli import SMOKE_OVERRIDES, main
from alphaspace.errors import CheckpointError, ConfigError
from alphaspace.train import rewards
from alphaspace.train.config import RLConfig, load_config
from alphaspace.train.rl import finish_rl, prepare_rl
from train_helpers import tiny_checkpoint, tiny_dataset

CONFIG = "configs/cpu-tiny-grpo.yaml"


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("rl")
    checkpoint = tiny_checkpoint(root / "model", max_position_embeddings=2048)
    return checkpoint, tiny_dataset(root / "data", samples=48)


def smoke_config(inputs, out, *more):
    checkpoint, dataset = inputs
    paths = [f"checkpoint={checkpoint}", f"dataset={dataset}", f"output_dir={out}"]
    return load_config(CONFIG, [*SMOKE_OVERRIDES, *paths, *more], cls=RLConfig)


def test_the_smoke_run_writes_the_run_folder(inputs, tmp_path):
    checkpoint, dataset = inputs
    out = tmp_path / "run"
    flags = ["--checkpoint", str(checkpoint), "--dataset", str(dataset), "--output-dir", str(out)]
    assert main(["rl", "--config", CONFIG, "--smoke", *flags]) == 0
    for name in ("config.yaml", "reward.png", "log_history.json", "model.safetensors", "reward_stats.json", "timing.json"):
        assert (out / name).is_file(), name
    history = json.loads((out / "log_history.json").read_text())
    logged = {key for row in history for key in row}
    assert {f"rewards/reward_{term}/mean" for term in rewards.TERMS} <= logged
    assert json.loads((out / "alphaspace.json").read_text())["rl_from"] == str(checkpoint)
    assert json.loads((out / "reward_stats.json").read_text())["scored"] == 8  # 2 steps of 4 completions
    timing = json.loads((out / "timing.json").read_text())
    parts = timing["generation_s"] + timing["scoring_s"] + timing["other_s"]
    assert timing["generation_s"] > 0 and timing["scoring_s"] > 0 and parts == pytest.approx(timing["seconds"])
    assert timing["plans_per_s"] > 0 and timing["rewards_per_s"] > 0


def test_bad_settings_are_refused_before_the_first_step(inputs, tmp_path):
    with pytest.raises(ConfigError, match="unknown reward succes"):
        smoke_config(inputs, tmp_path / "a", "rewards={succes: 1.0}")
    with pytest.raises(ConfigError, match="must divide"):
        smoke_config(inputs, tmp_path / "b", "num_generations=3")
    old = tmp_path / "old-model"
    shutil.copytree(inputs[0], old)
    metadata = json.loads((old / "alphaspace.json").read_text()) | {"format_version": 1}
    (old / "alphaspace.json").write_text(json.dumps(metadata))
    with pytest.raises(CheckpointError, match="retrain"):
        prepare_rl(smoke_config(inputs, tmp_path / "c", f"checkpoint={old}"))
    assert not (tmp_path / "c").exists()  # nothing written


def crash_unless_place(scene_json: str, task_json: str, answer: str, physics: bool) -> rewards.Scored:
    """A reward worker that dies on every episode but a place."""
    if json.loads(task_json)["kind"] != "place":
        os._exit(5)
    return rewards.score_answer(scene_json, task_json, answer, physics)


def test_a_crashing_reward_worker_does_not_stop_training(inputs, tmp_path, monkeypatch):
    class CrashingPool(rewards.RewardPool):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs, scorer=crash_unless_place)

    monkeypatch.setattr(rewards, "RewardPool", CrashingPool)
    config = smoke_config(inputs, tmp_path / "run", "reward_workers=2", "reward_timeout=4")
    result = finish_rl(prepare_rl(config))
    assert result.steps == 2
    stats = json.loads((tmp_path / "run" / "reward_stats.json").read_text())
    assert stats["scored"] == 8 and stats["failed"] >= 1


def test_the_loss_covers_each_sampled_completion_and_its_end_token_only(inputs, tmp_path):
    run = prepare_rl(smoke_config(inputs, tmp_path / "run"))
    sampled, built = [], []
    rollout = run.trainer.rollout_func

    def recording_rollout(prompts, trainer):
        output = rollout(prompts, trainer)
        sampled.append((output["prompt_ids"], output["completion_ids"]))
        return output

    run.trainer.rollout_func = recording_rollout
    generate = run.trainer._generate_and_score_completions

    def recording_generate(inputs_):
        output = generate(inputs_)
        built.append(output)
        return output

    run.trainer._generate_and_score_completions = recording_generate
    finish_rl(run)
    assert sampled and len(sampled) == len(built)
    eos = run.tokenizer.eos_token_id
    for (prompt_ids, completion_ids), output in zip(sampled, built, strict=True):
        mask = output["completion_mask"]
        for row, ids in enumerate(completion_ids):
            assert ids[-1] == eos  # every answer completed under the grammar and keeps its end token
            assert int(mask[row].sum()) == len(ids)  # the loss covers the completion, not its padding
            assert output["completion_ids"][row, : len(ids)].tolist() == ids
            # The prompt is context only: it sits in prompt_ids, outside the loss mask.
            prompt = output["prompt_ids"][row][output["prompt_mask"][row].bool()].tolist()
            assert prompt == prompt_ids[row]
