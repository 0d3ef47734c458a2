"""A seconds-long SFT run on a handful of samples, resume, and the checks that run before training."""

import json
import re
from pathlib import Path

import pytest
import trl  # noqa: F401  (a hard dependency: a broken install fails here, not skipped)

from alphaspace import tokens
from alphaspace.cli import REFUSED_EXIT
from alphaspace.tokens import FORMAT_VERSION
from alphaspace.train.config import ConfigError, load_config
from alphaspace.train.model import CheckpointError
from alphaspace.world import COLORS, REFUSAL_REASONS, Plan
from train_helpers import TINY_ARCHITECTURE, tiny_checkpoint, tiny_dataset


def _config(dataset, out, *extra):
    overrides = [
        "model=tiny",
        f"dataset={dataset}",
        f"output_dir={out}",
        f"model_overrides={json.dumps(TINY_ARCHITECTURE)}",
        "tokenizer_vocab_size=300",
        "max_length=512",
        "per_device_train_batch_size=4",
        "per_device_eval_batch_size=4",
        "max_eval_samples=4",
        "learning_rate=3e-3",
        "logging_steps=1",
        "save_steps=3",
        "max_steps=3",
        "torch_threads=1",
        *extra,
    ]
    return load_config(None, overrides)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return tiny_dataset(tmp_path_factory.mktemp("data") / "compact", samples=40)


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory):
    from alphaspace.train.sft import train

    out = tmp_path_factory.mktemp("runs") / "tiny"
    result = train(_config(dataset, out))
    return result


def test_training_writes_a_complete_run_folder(trained):
    run = trained.run_dir
    assert trained.steps == 3 and trained.train_tokens > 0
    assert trained.eval_loss is not None and trained.eval_loss > 0
    for name in ("config.json", "model.safetensors", "tokenizer.json", "config.yaml", "loss.png", "log_history.json"):
        assert (run / name).is_file(), name
    assert (run / "checkpoint-3" / "alphaspace.json").is_file()
    metadata = json.loads((run / "alphaspace.json").read_text())
    assert metadata["encoding"] == "compact" and metadata["model"] == "tiny"
    losses = [h["loss"] for h in json.loads((run / "log_history.json").read_text()) if "loss" in h]
    assert len(losses) == 3


def test_the_trained_checkpoint_plans_with_constrained_decoding(trained):
    from alphaspace.policies import ModelPolicy
    from train_helpers import episodes

    policy = ModelPolicy(trained.run_dir, max_new_tokens=1000)
    plans = policy.plan_batch(episodes(2, seed=9))  # three steps of training: a plan, or a refusal
    assert all(len(plan.actions) == 7 if isinstance(plan, Plan) else plan.reason in REFUSAL_REASONS for plan in plans)


def test_resume_continues_from_the_last_checkpoint(trained, dataset):
    from alphaspace.train.sft import train

    with pytest.raises(CheckpointError, match="--resume"):
        train(_config(dataset, trained.run_dir))
    result = train(_config(dataset, trained.run_dir, "max_steps=5", "save_steps=5"), resume=True)
    assert result.steps == 5 and result.resumed_at == 3
    assert (trained.run_dir / "checkpoint-5").is_dir()
    # Its speed counts its own two steps' tokens, not the three of the run before it.
    history = json.loads((trained.run_dir / "log_history.json").read_text())
    seen = [h["num_input_tokens_seen"] for h in history if "loss" in h and "num_input_tokens_seen" in h]
    assert result.train_tokens == seen[-1] - seen[2] > 0
    assert "trained steps 4-5" in result.describe()


def test_resume_refuses_a_run_folder_from_another_origin(trained, dataset):
    from alphaspace.train.sft import train

    before = (trained.run_dir / "config.yaml").read_text()
    with pytest.raises(CheckpointError, match="started from model tiny, this run names small"):
        train(_config(dataset, trained.run_dir, "model=small", "max_steps=9"), resume=True)
    assert (trained.run_dir / "config.yaml").read_text() == before  # nothing was touched


def test_resume_without_a_checkpoint_is_an_error(dataset, tmp_path):
    from alphaspace.train.sft import train

    with pytest.raises(CheckpointError, match="nothing to resume"):
        train(_config(dataset, tmp_path / "fresh"), resume=True)


def test_assistant_only_loss_is_the_default_and_train_on_prompt_switches_it(tmp_path, dataset):
    from alphaspace.train.sft import sft_arguments

    assert sft_arguments(_config(dataset, tmp_path), tmp_path, True).assistant_only_loss
    assert not sft_arguments(_config(dataset, tmp_path, "train_on_prompt=true"), tmp_path, True).assistant_only_loss


def test_lora_run_saves_the_adapter_and_a_merged_model(dataset, tmp_path):
    from alphaspace.train.sft import train

    out = tmp_path / "lora"
    result = train(_config(dataset, out, "lora.enabled=true", "lora.r=4", "max_steps=2"))
    assert result.steps == 2
    assert (out / "adapter" / "adapter_config.json").is_file()
    assert (out / "model.safetensors").is_file()


def test_dataset_in_another_encoding_is_refused_before_training(dataset, tmp_path):
    from alphaspace.train.sft import train

    with pytest.raises(ConfigError, match="'compact' encoding"):
        train(_config(dataset, tmp_path / "run", "encoding=desk"))
    checkpoint = tiny_checkpoint(tmp_path / "desk-model", encoding="desk")
    with pytest.raises(CheckpointError, match="trained on the 'desk' encoding"):
        train(_config(dataset, tmp_path / "run2", f"model={checkpoint}"))
    assert not (tmp_path / "run2" / "checkpoint-1").exists()


def test_an_older_prompt_format_is_refused(dataset, trained, tmp_path):
    """A dataset or checkpoint from the colour-first compact format (1) would train or plan silently wrong."""
    import shutil

    from alphaspace.errors import DatasetError
    from alphaspace.policies import ModelPolicy
    from alphaspace.train.sft import train
    from alphaspace.validate import validate_path

    old_data = Path(shutil.copytree(dataset, tmp_path / "old-data"))
    info = json.loads((old_data / "dataset_info.json").read_text())
    (old_data / "dataset_info.json").write_text(json.dumps({**info, "format_version": 1}))
    with pytest.raises(DatasetError, match=f"prompt format 1; this version writes format {FORMAT_VERSION}"):
        train(_config(old_data, tmp_path / "run"))
    assert not (tmp_path / "run").exists()
    with pytest.raises(DatasetError, match="generate it again"):
        validate_path(old_data)  # not a flood of per-row parse errors
    old_model = Path(shutil.copytree(trained.run_dir, tmp_path / "old-model"))
    metadata = json.loads((old_model / "alphaspace.json").read_text())
    assert metadata["format_version"] == FORMAT_VERSION
    (old_model / "alphaspace.json").write_text(json.dumps({**metadata, "format_version": 1}))
    with pytest.raises(CheckpointError, match="trained on prompt format 1"):
        ModelPolicy(old_model)
    # A format-5 checkpoint also lacks the yaw tokens: the format is what its error names.
    bare = tiny_checkpoint(tmp_path / "format-5", with_semantic_tokens=False)
    (bare / "alphaspace.json").write_text(json.dumps({**metadata, "format_version": 5}))
    with pytest.raises(CheckpointError, match="trained on prompt format 5; this version writes format 9"):
        ModelPolicy(bare)


def test_checkpoint_without_the_semantic_tokens_is_refused(dataset, tmp_path):
    from alphaspace.train.sft import train

    checkpoint = tiny_checkpoint(tmp_path / "bare", with_semantic_tokens=False)
    with pytest.raises(CheckpointError, match="lacks 804 of the 804 semantic tokens"):
        train(_config(dataset, tmp_path / "run", f"model={checkpoint}", "add_semantic_tokens=false"))


def test_plan_command_prints_the_reasoning_and_the_plan(trained, tmp_path, capsys, monkeypatch):
    from alphaspace.cli import main
    from alphaspace.decoding import grounding
    from train_helpers import episodes

    # Three steps of training leave the model as likely to refuse as to plan: the plan's printing is
    # tested with the grounded grammar's refusals taken away, a refusal's at the end with them back.
    monkeypatch.setattr(grounding, "refusal_options", lambda *args, **kwargs: [])
    scene, task = episodes(1, seed=21)[0]
    (tmp_path / "scene.json").write_text(scene.to_json())
    code = main(
        [
            "plan",
            "--checkpoint",
            str(trained.run_dir),
            "--scene",
            str(tmp_path / "scene.json"),
            "--instruction",
            task.instruction,
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "Reasoning:" in out and out.count("[") >= 7 and "  7. [" in out
    # Grounded (the default): the source line is one of the scene's; --ungrounded decodes too.
    source = next(line for line in out.splitlines() if line.startswith("Source") and ": <" in line)
    assert source.split(": ", 1)[1] in {tokens.compact_line(obj) for obj in scene.objects}
    arguments = ["plan", "--checkpoint", str(trained.run_dir), "--scene", str(tmp_path / "scene.json")]
    code = main([*arguments, "--instruction", task.instruction, "--ungrounded"])  # its refusals are its own
    out = capsys.readouterr().out
    assert (code, "  7. [" in out) == (0, True) or (code, "Refused (" in out) == (REFUSED_EXIT, True)
    # Any wording is answered; one that names nothing in the scene cannot be planned: the grammar
    # leaves the model only refusals, which plan prints with its reason and exits 3.
    monkeypatch.undo()
    absent = next(c for c in COLORS if all(o.color != c for o in scene.objects))
    assert main([*arguments, "--instruction", f"Could you juggle the {absent} moon, x=3, y=4?"]) == REFUSED_EXIT
    out = capsys.readouterr().out
    assert "  1. [" not in out and re.search(r"Refused \((absent|unsupported)\): ", out)


def test_train_command_reports_bad_config_before_training(tmp_path, capsys):
    from alphaspace.cli import main

    config = tmp_path / "bad.yaml"
    config.write_text("model: tiny\nbatch_size: 4\n")
    assert main(["train", "--config", str(config), "--output-dir", str(tmp_path / "run")]) == 2
    assert "unknown config key batch_size" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_checkpoint_reloads_the_tokenizer_it_was_trained_with(trained, dataset):
    """A Qwen2 checkpoint folder must not turn our BPE into a Qwen2 tokenizer (other pre-tokenizer)."""
    from alphaspace.policies import ModelPolicy
    from alphaspace.train.sft import TOKENIZER_DIR
    from alphaspace.train.tokenizer import load_tokenizer

    text = "<think>\nLocate the objects.\n- Source: the red cube is at [57, 10], coarse <|14-2|>\n</think>"
    expected = load_tokenizer(trained.run_dir / TOKENIZER_DIR)(text)["input_ids"]
    assert load_tokenizer(trained.run_dir)(text)["input_ids"] == expected
    assert ModelPolicy(trained.run_dir).tokenizer(text)["input_ids"] == expected


def _weights(run_dir):
    from safetensors.torch import load_file

    return load_file(str(Path(run_dir) / "model.safetensors"))


def test_a_seed_gives_the_same_model_and_training_changes_it(dataset, tmp_path):
    """Same seed, same step budget: the same weights (the demo's result holds in every run); another
    seed differs; and a short run lowers the loss and moves the weights from their start."""
    import torch

    from alphaspace.train.sft import train

    runs = {}
    for name, seed in (("first", 0), ("again", 0), ("other", 1)):
        runs[name] = train(_config(dataset, tmp_path / name, "max_steps=8", "save_steps=100", f"seed={seed}"))
    first, again, other = (_weights(runs[n].run_dir) for n in ("first", "again", "other"))
    assert all(torch.equal(first[k], again[k]) for k in first)
    assert any(not torch.equal(first[k], other[k]) for k in first)
    history = json.loads((runs["first"].run_dir / "log_history.json").read_text())
    losses = [h["loss"] for h in history if "loss" in h]
    assert len(losses) == 8 and sum(losses[-3:]) < sum(losses[:3])
    zero = train(_config(dataset, tmp_path / "zero", "max_steps=2", "save_steps=100", "learning_rate=1e-12"))
    moved = max((first[k] - _weights(zero.run_dir)[k]).abs().max().item() for k in first)
    assert moved > 1e-3
