"""Training configuration: one dataclass of plain values, loaded from YAML, overridable from the command line.

Every key of a YAML file must be a field of ``TrainConfig`` (an unknown key is an error before anything
starts); ``key=value`` overrides are parsed as YAML values (``learning_rate=3e-4``, ``lora.r=16``).
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from alphaspace.errors import ConfigError


@dataclass
class LoraSettings:
    """PEFT LoRA on every linear layer; the embedding rows of added tokens stay trainable."""

    enabled: bool = False
    r: int = 16
    alpha: int = 32
    dropout: float = 0.05
    target_modules: str | list[str] = "all-linear"


class _Saved:
    """What every config does with its values: a plain dict, and the run folder's config.yaml."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    def save(self, path: Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))


@dataclass
class TrainConfig(_Saved):
    # What to train: a preset of ``alphaspace.train.model.PRESETS`` or a Hub id / local checkpoint folder.
    model: str = "tiny"
    # Architecture overrides for the random presets (Qwen2Config fields, e.g. hidden_size).
    model_overrides: dict[str, Any] = field(default_factory=dict)
    # A tokenizer folder or Hub id; empty: the pretrained model's own, or (random presets) one built
    # from the training corpus.
    tokenizer: str = ""
    tokenizer_vocab_size: int = 1024
    add_semantic_tokens: bool = True
    dataset: str = "data/compact"
    output_dir: str = "runs/sft"
    # Empty: take the dataset's encoding. Set, it must match the dataset's.
    encoding: str = ""
    max_train_samples: int = 0  # 0: all
    max_eval_samples: int = 256
    max_length: int = 4096
    train_on_prompt: bool = False
    packing: bool = False
    padding_free: bool = False
    group_by_length: bool = False
    num_train_epochs: float = 1.0
    max_steps: int = -1
    max_minutes: float = 0.0  # 0: no time budget
    # What the budget counts: wall (elapsed) or cpu (process CPU time / threads: core-minutes, the
    # same on an idle machine and on one shared with other jobs).
    budget_clock: str = "wall"
    per_device_train_batch_size: int = 16
    per_device_eval_batch_size: int = 32
    gradient_accumulation_steps: int = 1
    learning_rate: float = 1e-4
    lr_scheduler_type: str = "cosine"
    warmup_ratio: float = 0.1
    weight_decay: float = 0.0
    max_grad_norm: float = 1.0
    bf16: bool = False
    gradient_checkpointing: bool = False
    use_cpu: bool = True
    torch_threads: int = 0  # 0: torch's default
    logging_steps: int = 10
    eval_steps: int = 0  # 0: evaluate only at the end
    save_steps: int = 500
    save_total_limit: int = 2
    seed: int = 0
    dataloader_num_workers: int = 0
    report_to: str = "none"
    lora: LoraSettings = field(default_factory=LoraSettings)

    def check(self) -> None:
        positive = {
            "tokenizer_vocab_size": self.tokenizer_vocab_size,
            "max_length": self.max_length,
            "per_device_train_batch_size": self.per_device_train_batch_size,
            "per_device_eval_batch_size": self.per_device_eval_batch_size,
            "gradient_accumulation_steps": self.gradient_accumulation_steps,
            "logging_steps": self.logging_steps,
            "save_steps": self.save_steps,
        }
        for name, value in positive.items():
            if value < 1:
                raise ConfigError(f"{name} must be at least 1, got {value}")
        if not 0.0 <= self.warmup_ratio < 1.0:
            raise ConfigError(f"warmup_ratio must be in [0, 1), got {self.warmup_ratio}")
        if self.learning_rate <= 0:
            raise ConfigError(f"learning_rate must be positive, got {self.learning_rate}")
        if self.max_minutes < 0:
            raise ConfigError(f"max_minutes must be 0 (no budget) or positive, got {self.max_minutes}")
        if self.budget_clock not in ("wall", "cpu"):
            raise ConfigError(f"budget_clock must be wall or cpu, got {self.budget_clock!r}")
        if self.encoding and self.encoding not in ("desk", "compact"):
            raise ConfigError(f"encoding must be desk or compact, got {self.encoding!r}")
        if self.lora.enabled and self.lora.r < 1:
            raise ConfigError(f"lora.r must be at least 1, got {self.lora.r}")


@dataclass
class RLConfig(_Saved):
    """``alphaspace rl``: GRPO (TRL's ``GRPOTrainer``) from an SFT checkpoint, rewarded by the judges
    (``alphaspace.train.rewards``)."""

    checkpoint: str = "demo-output/model"  # a folder written by alphaspace train
    dataset: str = "data/compact"  # prompts, scenes and tasks from its train split (no plans are used)
    output_dir: str = "runs/rl"
    max_train_samples: int = 2000  # 0: all
    num_generations: int = 4  # completions per prompt (the group)
    per_device_train_batch_size: int = 8  # completions per step; a multiple of num_generations
    gradient_accumulation_steps: int = 1
    max_steps: int = 100
    learning_rate: float = 1e-5
    lr_scheduler_type: str = "constant"
    beta: float = 0.0  # KL to the starting model (0: no reference model)
    loss_type: str = "dapo"
    temperature: float = 1.0
    max_completion_length: int = 512
    # Reward terms and their weights (rewards.TERMS); each is logged.
    rewards: dict[str, float] = field(
        default_factory=lambda: {"success": 1.0, "valid": 0.1, "grasped": 0.1, "lifted": 0.1, "placed": 0.1}
    )
    physics_fraction: float = 0.0  # share of completions also judged in physics (success from physics)
    reward_workers: int = 2  # 0: score in the training process
    reward_timeout: float = 60.0  # seconds a batch's scoring may take; later answers score 0
    grammar: str = "grounded"  # what rollouts sample under: grounded | plain (our fast decoder) | none
    # Leave out of the loss the tokens the grammar forced (the only one allowed): the model chose none
    # of them, and pushing their probabilities up or down only moves mass the grammar masks anyway.
    mask_forced_tokens: bool = True
    use_vllm: bool = False  # TRL's vLLM generation (GPU; the grammar is then not applied)
    vllm_mode: str = "colocate"
    bf16: bool = False
    use_cpu: bool = True
    gradient_checkpointing: bool = False
    torch_threads: int = 0
    logging_steps: int = 1
    save_steps: int = 50
    save_total_limit: int = 2
    seed: int = 0
    report_to: str = "none"
    lora: LoraSettings = field(default_factory=LoraSettings)

    def check(self) -> None:
        from alphaspace.train.rewards import TERMS

        for name in ("num_generations", "per_device_train_batch_size", "max_steps", "max_completion_length"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.num_generations < 2:
            raise ConfigError(f"num_generations must be at least 2 (GRPO compares a group), got {self.num_generations}")
        batch = self.per_device_train_batch_size * self.gradient_accumulation_steps
        if batch % self.num_generations:
            raise ConfigError(
                f"num_generations ({self.num_generations}) must divide the completions per step "
                f"(per_device_train_batch_size x gradient_accumulation_steps = {batch})"
            )
        unknown = sorted(set(self.rewards) - set(TERMS))
        if unknown or not self.rewards:
            raise ConfigError(f"unknown reward {', '.join(unknown) or '(none given)'}; known: {', '.join(TERMS)}")
        if self.grammar not in ("grounded", "plain", "none"):
            raise ConfigError(f"grammar must be grounded, plain or none, got {self.grammar!r}")
        if not 0.0 <= self.physics_fraction <= 1.0:
            raise ConfigError(f"physics_fraction must be in [0, 1], got {self.physics_fraction}")
        if self.temperature <= 0 or self.learning_rate <= 0:
            raise ConfigError("temperature and learning_rate must be positive")


def _build(cls: type, values: dict[str, Any], where: str) -> Any:
    if not isinstance(values, dict):
        raise ConfigError(f"{where or 'the config'} must be a mapping, got {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(
            f"unknown config key{'s' if len(unknown) > 1 else ''} {', '.join(where + k for k in unknown)}; "
            f"allowed: {', '.join(fields)}"
        )
    kwargs = {}
    for name, value in values.items():
        if name == "lora":
            value = _build(LoraSettings, value or {}, "lora.")
        kwargs[name] = value
    return cls(**kwargs)


def _set(values: dict[str, Any], dotted: str, raw: str) -> None:
    *parents, last = dotted.split(".")
    node = values
    for part in parents:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"override {dotted}: {part} is not a section")
    node[last] = yaml.safe_load(raw) if raw != "" else ""


def load_config(
    path: Path | str | None = None, overrides: list[str] | tuple[str, ...] = (), cls: type = TrainConfig
) -> Any:
    """The config in ``path`` (YAML) with ``key=value`` overrides applied, checked: a ``TrainConfig``
    (or ``cls``, e.g. ``RLConfig``)."""
    values: dict[str, Any] = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"config file {path} does not exist")
        try:
            values = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as error:
            raise ConfigError(f"{path} is not valid YAML: {error}") from None
        if not isinstance(values, dict):
            raise ConfigError(f"{path} must hold a mapping of config keys")
    for override in overrides:
        key, sign, raw = override.partition("=")
        if not sign or not key.strip():
            raise ConfigError(f"overrides look like key=value (e.g. learning_rate=3e-4), got {override!r}")
        _set(values, key.strip(), raw.strip())
    config = _build(cls, values, "")
    default = cls()
    for f in dataclasses.fields(cls):
        setattr(config, f.name, _coerce(f.name, getattr(config, f.name), getattr(default, f.name)))
    for f in dataclasses.fields(LoraSettings):
        setattr(
            config.lora, f.name, _coerce(f"lora.{f.name}", getattr(config.lora, f.name), getattr(default.lora, f.name))
        )
    config.check()
    return config


def _coerce(name: str, value: Any, default: Any) -> Any:
    """``value`` checked against the type of the field's default (YAML reads ``3e-4`` as text)."""
    if isinstance(default, float) and isinstance(value, str):
        with contextlib.suppress(ValueError):
            value = float(value)
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, str) and name != "lora.target_modules":
        ok = isinstance(value, str)
    elif isinstance(default, dict):
        ok = isinstance(value, dict)
    else:
        ok = True
    if not ok:
        raise ConfigError(f"{name} must be a {type(default).__name__}, got {value!r}")
    return float(value) if isinstance(default, float) else value
