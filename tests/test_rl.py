"""``alphaspace rl``: the smoke run end to end, bad settings refused before the first step, a crashing
reward worker that does not stop training, and the loss mask over our rollouts."""

from __future__ import annotations

import json
import os
import shutil

import pytest

from alphaspace import tokens
from alphaspace.cli import SMOKE_OVERRIDES, main
from alphaspace.errors import CheckpointError, ConfigError
from alphaspace.train import rewards
from alphaspace.train.config import RLConfig, load_config
from alphaspace.train.rl import finish_rl, load_prompts, prepare_rl
from alphaspace.world import Refusal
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
    written = ("config.yaml", "reward.png", "log_history.json", "model.safetensors", "reward_stats.json", "timing.json")
    for name in written:
        assert (out / name).is_file(), name
    history = json.loads((out / "log_history.json").read_text())
    logged = {key for row in history for key in row}
    assert {f"rewards/reward_{term}/mean" for term in rewards.TERMS} <= logged
    assert json.loads((out / "alphaspace.json").read_text())["rl_from"] == str(checkpoint)
    assert json.loads((out / "reward_stats.json").read_text())["scored"] == 8  # 2 steps of 4 completions
    timing = json.loads((out / "timing.json").read_text())
    # Generation and scoring are timed apart and leave time over for TRL's own work (the optimiser).
    assert timing["generation_s"] > 0 and timing["scoring_s"] > 0 and 0 < timing["other_s"] < timing["seconds"]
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


def test_resume_refuses_a_run_folder_of_another_checkpoint_before_touching_it(inputs, tmp_path):
    import yaml

    checkpoint, _ = inputs
    other = tmp_path / "other-model"
    shutil.copytree(checkpoint, other)
    run = tmp_path / "run"
    shutil.copytree(checkpoint, run / "checkpoint-2")  # a run folder of GRPO from `other`
    saved = smoke_config(inputs, run, f"checkpoint={other}")
    saved.save(run / "config.yaml")
    before = (run / "config.yaml").read_text()
    with pytest.raises(CheckpointError, match=f"started from checkpoint {other}, this run names {checkpoint}"):
        prepare_rl(smoke_config(inputs, run), resume=True)
    assert (run / "config.yaml").read_text() == before
    # The same origin, but the checkpoint to resume has another vocabulary: refused too.
    smoke_config(inputs, run).save(run / "config.yaml")
    resized = json.loads((run / "checkpoint-2" / "config.json").read_text())
    (run / "checkpoint-2" / "config.json").write_text(json.dumps(resized | {"vocab_size": 77}))
    with pytest.raises(CheckpointError, match="vocabulary has 77 tokens"):
        prepare_rl(smoke_config(inputs, run), resume=True)
    assert yaml.safe_load((run / "config.yaml").read_text())["checkpoint"] == str(checkpoint)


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


def test_the_loss_covers_the_tokens_each_sampled_completion_chose(inputs, tmp_path):
    run = prepare_rl(smoke_config(inputs, tmp_path / "run"))
    sampled, built = [], []
    rollout = run.trainer.rollout_func

    def recording_rollout(prompts, trainer):
        output = rollout(prompts, trainer)
        sampled.append((output["prompt_ids"], output["completion_ids"], output["env_mask"]))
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
    for (prompt_ids, completion_ids, decisions), output in zip(sampled, built, strict=True):
        mask = output["completion_mask"]
        for row, ids in enumerate(completion_ids):
            assert ids[-1] == eos  # every answer completed under the grammar and keeps its end token
            assert int(mask[row].sum()) == len(ids)  # the completion, not its padding
            # The loss covers the tokens the model chose: fewer than all, the forced end token left out.
            chosen = decisions[row]
            loss_mask = (mask[row] * output["tool_mask"][row])[: len(ids)].tolist()
            assert loss_mask == chosen and 0 < sum(chosen) < len(ids) and chosen[-1] == 0
            assert output["completion_ids"][row, : len(ids)].tolist() == ids
            # The prompt is context only: it sits in prompt_ids, outside the loss mask.
            prompt = output["prompt_ids"][row][output["prompt_mask"][row].bool()].tolist()
            assert prompt == prompt_ids[row]


def test_rollouts_and_rewards_read_the_chat_templates_prefill(inputs, tmp_path):
    """A template whose generation prompt writes ``<think>`` (DeepSeek-R1's): the grammar starts after
    it and the rewards read it back, so every sampled answer parses."""
    from transformers import AutoModelForCausalLM

    from alphaspace.train.rl import GrammarRollout
    from alphaspace.train.tokenizer import load_tokenizer

    checkpoint, _ = inputs
    tokenizer = load_tokenizer(checkpoint)
    end = "<|assistant|>{%- endif -%}"
    template = tokenizer.chat_template.replace(end, "<|assistant|>{{ '<think>\\n' }}{%- endif -%}")
    assert template != tokenizer.chat_template
    tokenizer.chat_template = template
    config = smoke_config(inputs, tmp_path / "run")
    rollout = GrammarRollout(config, tokenizer)
    assert rollout.prefill == "<think>\n"
    prompts = load_prompts(config, "compact").select(range(2))
    model = AutoModelForCausalLM.from_pretrained(checkpoint)
    _, completions, _ = rollout.sample(model, [row["prompt"][0]["content"] for row in prompts])
    texts = [tokenizer.decode(ids, skip_special_tokens=True) for ids in completions]
    assert not any(text.lstrip().startswith("<think>") for text in texts)  # the prompt wrote it
    functions = rewards.RewardFunctions(rewards.RewardPool(workers=0), ["valid"], rollout.prefill)
    scored = functions.scores(texts, prompts["scene"], prompts["task"])
    for text, score in zip(texts, scored, strict=True):  # a plan, or a refusal, which earns nothing here
        refused = isinstance(tokens.parse_reply(rollout.prefill + text), Refusal)
        assert score.terms["valid"] == (0.0 if refused else 1.0), score.error
        assert not refused or "is a refusal" in score.error


def test_a_best_of_n_answer_is_kept_when_it_succeeds():
    from alphaspace.train.rejection import choose

    assert choose([0.4, 1.4, 1.3, 1.4], [False, True, True, True], keep=1) == [1]
    assert choose([0.4, 1.4, 1.3, 1.4], [False, True, True, True], keep=2) == [1, 3]
    assert choose([1.4, 0.2], [False, False], keep=1) == []


def pass_place(scene_json: str, task_json: str, answer: str, physics: bool) -> rewards.Scored:
    """A judge that passes every place answer that parses (the sampling model is random)."""
    scored = rewards.score_answer(scene_json, task_json, answer, physics)
    passed = scored.terms["valid"] == 1.0 and json.loads(task_json)["kind"] == "place"
    return rewards.Scored(scored.terms | {"success": float(passed)}, scored.judge)


def test_rejection_sampling_writes_the_passing_answers_as_a_dataset(inputs, tmp_path, monkeypatch):
    from alphaspace import tokens
    from alphaspace.dataset import load
    from alphaspace.train.config import TrainConfig
    from alphaspace.train.sft import load_conversations

    class PlacePool(rewards.RewardPool):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs, scorer=pass_place)

    monkeypatch.setattr(rewards, "RewardPool", PlacePool)
    # The random model refuses as often as it plans; what is kept is tested on plans (the grounded
    # grammar's refusals taken away; a refusal earns nothing, test_rollouts_and_rewards_...).
    from alphaspace.decoding import grounding

    monkeypatch.setattr(grounding, "refusal_options", lambda *args, **kwargs: [])
    checkpoint, dataset = inputs
    out = tmp_path / "best-of"
    args = ["rejection", "--config", CONFIG, "--checkpoint", str(checkpoint), "--dataset", str(dataset)]
    args += ["--out", str(out), "max_train_samples=6", "num_generations=2", "per_device_train_batch_size=4"]
    args += ["max_completion_length=1000", "reward_workers=0", "physics_fraction=0"]
    assert main(args) == 0
    kept = load(out)["train"]
    source = [row for row in load(dataset)["train"] if not row["refusal"]][:6]  # rejection samples plans only
    places = [row for row in source if row["task_kind"] == "place"]
    assert len(kept) == len(places) > 0  # one row per place prompt, none for the others
    prompts = [original["Conversation"][0] for original in places]
    for row in kept:
        original = places[prompts.index(row["Conversation"][0])]
        assert row["scene"] == original["scene"]
        plan = tokens.parse_answer(row["Conversation"][1]["content"])
        assert row["solution"] == plan.to_lists() and row["Thinking"] == plan.reasoning
    info = json.loads((out / "dataset_info.json").read_text())
    assert info["rejection"]["summary"]["prompts"] == 6 and info["rejection"]["summary"]["sampled"] == 12
    train, _, encoding = load_conversations(TrainConfig(dataset=str(out)))
    assert len(train) == len(kept) and encoding == "compact"  # alphaspace train reads it
    assert main(args) == 2  # the folder exists: refused, and left as it was
    assert len(load(out)["train"]) == len(kept)
