from pathlib import Path

import pytest

from alphaspace.train.config import ConfigError, TrainConfig, load_config

CONFIGS = sorted(Path(__file__).resolve().parent.parent.joinpath("configs").glob("*.yaml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_preset_config_loads(path):
    if path.stem.endswith("-grpo"):  # alphaspace rl's
        from alphaspace.train.config import RLConfig

        assert isinstance(load_config(path, cls=RLConfig), RLConfig)
        return
    config = load_config(path)
    assert isinstance(config, TrainConfig)


def test_the_presets_exist_and_paper_has_the_published_hyperparameters():
    names = {p.name for p in CONFIGS}
    assert {"cpu-tiny.yaml", "small.yaml", "paper-1.5b.yaml"} <= names
    paper = load_config(Path(CONFIGS[0]).parent / "paper-1.5b.yaml")
    assert paper.model == "paper"
    assert (paper.learning_rate, paper.lr_scheduler_type, paper.warmup_ratio) == (1e-4, "cosine", 0.1)
    assert (paper.per_device_train_batch_size, paper.max_length, paper.bf16) == (16, 4096, True)
    assert not paper.lora.enabled and not paper.use_cpu


def test_unknown_key_is_an_error_that_names_it(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("model: tiny\nlearnig_rate: 0.1\n")
    with pytest.raises(ConfigError, match="learnig_rate"):
        load_config(path)
    path.write_text("lora:\n  rank: 4\n")
    with pytest.raises(ConfigError, match=r"lora\.rank"):
        load_config(path)
    with pytest.raises(ConfigError, match="warmup"):
        load_config(None, ["warmup=0.1"])


def test_overrides_are_typed_yaml_values():
    config = load_config(
        None, ["learning_rate=3e-4", "lora.r=8", "lora.enabled=true", "model_overrides={hidden_size: 64}"]
    )
    assert config.learning_rate == pytest.approx(3e-4)
    assert config.lora.r == 8 and config.lora.enabled
    assert config.model_overrides == {"hidden_size": 64}
    assert load_config(None, ["max_steps=5"]).max_steps == 5


@pytest.mark.parametrize(
    "override, message",
    [
        ("max_steps=many", "max_steps must be a int"),
        ("learning_rate=-1", "learning_rate must be positive"),
        ("warmup_ratio=1.5", "warmup_ratio"),
        ("encoding=binary", "encoding"),
        ("no-equals-sign", "key=value"),
    ],
)
def test_bad_values_are_refused(override, message):
    with pytest.raises(ConfigError, match=message):
        load_config(None, [override])


def test_missing_file_and_non_mapping(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "absent.yaml")
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(path)
