"""``alphaspace rl``: GRPO on TRL's ``GRPOTrainer`` from an SFT checkpoint, rewarded by our judges.

* **Prompts** come from a dataset's train split: each row's prompt, scene and task. Its plans are
  never used; the reward (``alphaspace.train.rewards``) scores whatever the model writes by running it.
* **Rollouts** sample under our answer grammar (``grammar: grounded`` or ``plain``) with our fast
  decoder over the model being trained (rebuilt from its weights at every generation; TRL's
  ``generation_kwargs`` cannot take a grammar, so this is a ``rollout_func``). TRL's loss then uses the
  unconstrained model's log-probabilities of the sampled tokens. ``grammar: none`` and ``use_vllm``
  leave generation to TRL.
* **The run folder** is ``alphaspace train``'s: the resolved config, checkpoints (``--resume``), the
  final model with its metadata, ``log_history.json`` and ``reward.png`` (reward, success, KL and
  completion length against the step).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from alphaspace import tokens
from alphaspace.errors import CheckpointError, ConfigError
from alphaspace.train.config import RLConfig


@dataclass(frozen=True)
class RLResult:
    run_dir: Path
    steps: int
    seconds: float
    rewards: dict[str, float]  # the last logged mean of each term
    timing: dict[str, float | None]  # ``time_split``

    def describe(self) -> str:
        terms = ", ".join(f"{k} {v:.3f}" for k, v in self.rewards.items())
        split = self.timing
        lines = [f"GRPO: {self.steps} steps in {self.seconds / 60:.1f} min -> {self.run_dir}", f"last rewards: {terms}"]
        if split.get("generation_share") is not None:
            lines.append(
                f"time: generation {split['generation_share']:.0%} ({split['plans_per_s']:.2f} plans/s), "
                f"scoring {split['scoring_share']:.0%} ({split['rewards_per_s']:.1f} rewards/s), "
                f"optimisation and the rest {split['other_share']:.0%}"
            )
        return "\n".join(lines)


def time_split(seconds: float, rollout: GrammarRollout | None, stats: Any) -> dict[str, float | None]:
    """Where a run's wall time went: generation (our rollouts; None when TRL generates), scoring (the
    reward pool) and the rest (TRL's log-probabilities, the backward pass and the optimiser step), with
    the rollouts' plans per second and the pool's rewards per second."""
    scoring = float(stats.seconds)
    generation = rollout.seconds if rollout is not None else None
    other = seconds - scoring - (generation or 0.0)
    total = max(seconds, 1e-9)
    return {
        "seconds": seconds,
        "generation_s": generation,
        "scoring_s": scoring,
        "other_s": other,
        "generation_share": None if generation is None else generation / total,
        "scoring_share": scoring / total,
        "other_share": other / total,
        "plans_per_s": None if not generation else rollout.completions / generation,  # type: ignore[union-attr]
        "tokens_per_s": None if not generation else rollout.tokens / generation,  # type: ignore[union-attr]
        "rewards_per_s": stats.scored / scoring if scoring else None,
        "kinematic_share": 1.0 - stats.physics / stats.scored if stats.scored else None,
    }


def check_checkpoint(path: Path) -> str:
    """The checkpoint's encoding; ``CheckpointError`` for one of another prompt format or none."""
    from alphaspace.train.model import read_metadata

    if not (path / "config.json").is_file():
        raise CheckpointError(f"{path} is not a model checkpoint (no config.json)")
    metadata = read_metadata(path)
    mismatch = tokens.format_mismatch(metadata.get("format_version"))
    if mismatch:
        raise CheckpointError(f"{path} was trained on {mismatch}: retrain it (alphaspace train) before RL")
    encoding = metadata.get("encoding")
    if encoding not in tokens.ENCODINGS:
        raise CheckpointError(f"{path} records no prompt encoding")
    return str(encoding)


def train_split(config: RLConfig, encoding: str) -> Any:
    """The config's dataset's train split (its first ``max_train_samples`` rows), checked to be in the
    checkpoint's ``encoding``."""
    from alphaspace.dataset import load, read_info

    path = Path(config.dataset)
    written = str(read_info(path).get("config", {}).get("encoding", ""))
    if written != encoding:
        raise ConfigError(f"dataset {path} is in the {written!r} encoding; the checkpoint reads {encoding!r}")
    train = load(path).get("train")
    if train is None:
        raise ConfigError(f"dataset {path} has no train split")
    if "refusal" in train.column_names:  # the rewards judge plans: a refusal's row has no task to reward
        train = train.filter(lambda row: not row["refusal"])
    if config.max_train_samples:
        train = train.select(range(min(config.max_train_samples, len(train))))
    return train


def load_prompts(config: RLConfig, encoding: str) -> Any:
    """The train split as ``prompt`` (one user message), ``scene`` and ``task`` columns."""
    train = train_split(config, encoding)

    def row(sample: dict[str, Any]) -> dict[str, Any]:
        return {"prompt": [sample["Conversation"][0]], "scene": sample["scene"], "task": sample["task"]}

    return train.map(row, remove_columns=[c for c in train.column_names if c not in ("scene", "task")])


class GrammarRollout:
    """TRL's ``rollout_func``: one sampled completion per prompt (TRL repeats each prompt
    ``num_generations`` times), under the answer grammar, by our decoder over the current weights."""

    def __init__(self, config: RLConfig, tokenizer: Any) -> None:
        from alphaspace.decoding import AnswerGrammar
        from alphaspace.policies.model import chat_prefill, steps_reserve

        reserve = steps_reserve(config.grammar == "grounded")
        if config.max_completion_length <= reserve:
            raise ConfigError(
                f"max_completion_length must exceed the {reserve} tokens the steps may need, got "
                f"{config.max_completion_length}"
            )
        self.config = config
        self.tokenizer = tokenizer
        self.eos_ids = {int(tokenizer.eos_token_id)}
        self.pad_id = tokenizer.pad_token_id if tokenizer.pad_token_id is not None else tokenizer.eos_token_id
        # What the chat template's generation prompt writes of the answer (``<think>``): the grammar
        # starts after it, and the rewards read it back in front of each completion.
        self.prefill = chat_prefill(tokenizer)
        # The reasoning may take what the steps do not need, so that every answer completes.
        self.grammar = AnswerGrammar(tokenizer, self.prefill, reasoning_budget=config.max_completion_length - reserve)
        self.calls = 0
        self.seconds = 0.0  # wall time in generation, grammars included
        self.completions = 0
        self.tokens = 0

    def __call__(self, prompts: list[Any], trainer: Any) -> dict[str, Any]:
        model = trainer.accelerator.unwrap_model(trainer.model)
        texts = [prompt[-1]["content"] if isinstance(prompt, list) else str(prompt) for prompt in prompts]
        prompt_ids, completion_ids, decisions = self.sample(model, texts, masks=self.config.mask_forced_tokens)
        output = {"prompt_ids": prompt_ids, "completion_ids": completion_ids, "logprobs": None}
        if decisions is not None:  # TRL's env_mask: the loss covers the tokens the model chose
            output["env_mask"] = decisions
        return output

    def sample(
        self, model: Any, texts: list[str], masks: bool = False
    ) -> tuple[list[list[int]], list[list[int]], list[list[int]] | None]:
        """One completion of each user message in ``texts`` by ``model``, under the grammar, seeded by the
        config's seed, the call's number and the row: the prompts' and completions' token ids (an
        answer that ended keeps its end token, so the policy learns to stop) and, with ``masks``, each
        completion's ``decision_mask``."""
        from alphaspace.dataset import splitmix64
        from alphaspace.decoding import Qwen2Decoder, Sampler
        from alphaspace.policies.model import prompt_token_ids

        started = time.monotonic()
        decoder = Qwen2Decoder(model, lookahead=0)  # rebuilt: the weights moved since the last call
        prompt_ids, grammars, samplers = [], [], []
        for k, text in enumerate(texts):
            prompt_ids.append(prompt_token_ids(self.tokenizer, text))
            grammars.append(self._grammar(text))
            seed = splitmix64(self.config.seed * 1_000_003 + self.calls * 10_007 + k)
            samplers.append(Sampler(self.config.temperature, seed))
        self.calls += 1
        was_training = model.training
        model.eval()
        completions = decoder.generate(
            prompt_ids, self.config.max_completion_length, self.eos_ids, self.pad_id, grammars, samplers
        )
        model.train(was_training)
        eos = min(self.eos_ids)
        limit = self.config.max_completion_length
        completion_ids = [[*ids, eos] if len(ids) < limit else ids for ids in completions]
        decisions = None
        if masks:
            decisions = [decision_mask(g, ids) for g, ids in zip(grammars, completion_ids, strict=True)]
        self.seconds += time.monotonic() - started
        self.completions += len(completion_ids)
        self.tokens += sum(len(ids) for ids in completion_ids)
        return prompt_ids, completion_ids, decisions

    def _grammar(self, prompt: str) -> Any:
        if self.config.grammar == "plain":
            return self.grammar
        from alphaspace.policies.model import grounded_in

        scene, instruction = tokens.decode_compact(prompt) if "<scene>" in prompt else tokens.decode_desk(prompt)
        return grounded_in(self.grammar, scene, instruction)


def decision_mask(grammar: Any, ids: list[int]) -> list[int]:
    """1 for each token of ``ids`` the grammar left to the model (two or more allowed), 0 for one it
    forced (the only token allowed, the end token of a complete answer included)."""
    state = grammar.start
    mask = []
    for token in ids:
        if grammar.is_final(state):
            mask.append(0)
            continue
        mask.append(int(len(grammar.allowed(state)) > 1))
        state = grammar.advance(state, token)
    return mask


def grpo_arguments(config: RLConfig, run_dir: Path) -> Any:
    from trl import GRPOConfig

    return GRPOConfig(
        output_dir=str(run_dir),
        num_generations=config.num_generations,
        per_device_train_batch_size=config.per_device_train_batch_size,
        gradient_accumulation_steps=config.gradient_accumulation_steps,
        max_steps=config.max_steps,
        learning_rate=config.learning_rate,
        lr_scheduler_type=config.lr_scheduler_type,
        beta=config.beta,
        loss_type=config.loss_type,
        temperature=config.temperature,
        max_completion_length=config.max_completion_length,
        reward_weights=list(config.rewards.values()),
        use_vllm=config.use_vllm,
        vllm_mode=config.vllm_mode,
        bf16=config.bf16,
        use_cpu=config.use_cpu,
        activation_checkpointing=config.gradient_checkpointing,  # transformers >= 5.23 name
        logging_steps=config.logging_steps,
        save_strategy="steps",
        save_steps=config.save_steps,
        save_total_limit=config.save_total_limit,
        seed=config.seed,
        report_to=config.report_to,
    )


def plot_rewards(history: list[dict[str, Any]], path: Path) -> None:
    """reward.png: the total reward, success, KL and completion length against the step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("reward", "total reward"),
        ("rewards/reward_success/mean", "success (reward term)"),
        ("kl", "KL to the start"),
        ("completions/mean_length", "completion length (tokens)"),
    ]
    figure, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2))
    for axis, (key, title) in zip(axes, panels, strict=True):
        points = [(row["step"], row[key]) for row in history if key in row and "step" in row]
        if points:
            axis.plot(*zip(*points, strict=True), marker="o", markersize=3)
        else:  # e.g. the KL with beta 0 (no reference model)
            axis.text(0.5, 0.5, "not logged", ha="center", va="center", transform=axis.transAxes, color="grey")
        axis.set_title(title)
        axis.set_xlabel("step")
        axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def timing_log(path: Path, rollout: GrammarRollout | None, pool: Any) -> Any:
    """A trainer callback that rewrites ``path`` with the run's ``time_split`` at every log step, so a
    run stopped early still says where its time went."""
    from transformers import TrainerCallback

    class TimingLog(TrainerCallback):
        started = 0.0

        def on_train_begin(self, args: Any, state: Any, control: Any, **kwargs: Any) -> None:
            self.started = time.monotonic()

        def on_log(self, args: Any, state: Any, control: Any, **kwargs: Any) -> None:
            timing = time_split(time.monotonic() - self.started, rollout, pool.stats) | {"step": state.global_step}
            path.write_text(json.dumps(timing, indent=1))

    return TimingLog()


@dataclass
class Run:
    """A GRPO run set up and not yet started: the trainer, its reward pool and where it writes."""

    config: RLConfig
    trainer: Any
    pool: Any
    tokenizer: Any
    encoding: str
    run_dir: Path
    last_checkpoint: str | None
    rollout: GrammarRollout | None = None


def prepare_rl(config: RLConfig, resume: bool = False) -> Run:
    """Everything checked and built before the first step: the config, the checkpoint's prompt format,
    the dataset's encoding, the run folder, the reward pool and the trainer."""
    import torch
    from transformers import AutoModelForCausalLM
    from trl import GRPOTrainer

    from alphaspace.policies.model import chat_prefill
    from alphaspace.train import rewards as reward_module
    from alphaspace.train.sft import check_resume_origin, check_resume_vocabulary, lora_config, resume_point
    from alphaspace.train.tokenizer import load_tokenizer

    config.check()
    checkpoint = Path(config.checkpoint)
    encoding = check_checkpoint(checkpoint)
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    run_dir = Path(config.output_dir)
    last = resume_point(run_dir, resume)
    check_resume_origin(run_dir, last, "checkpoint", config.checkpoint)
    vocabulary = json.loads((checkpoint / "config.json").read_text()).get("vocab_size")
    check_resume_vocabulary(last, int(vocabulary), f"checkpoint {checkpoint}")
    prompts = load_prompts(config, encoding)
    tokenizer = load_tokenizer(checkpoint)
    dtype = torch.bfloat16 if config.bf16 else torch.float32
    model = AutoModelForCausalLM.from_pretrained(checkpoint, dtype=dtype)
    rollout = None
    if config.grammar != "none" and not config.use_vllm:
        if config.lora.enabled or model.config.model_type != "qwen2" or dtype != torch.float32:
            raise ConfigError(
                "grammar rollouts decode with our float32 Qwen2 decoder: set grammar: none for this model"
            )
        rollout = GrammarRollout(config, tokenizer)
    pool = reward_module.RewardPool(config.reward_workers, config.reward_timeout, config.physics_fraction, config.seed)
    rewards = reward_module.RewardFunctions(pool, list(config.rewards), chat_prefill(tokenizer))
    trainer = GRPOTrainer(
        model=model,
        reward_funcs=rewards.functions(),
        args=grpo_arguments(config, run_dir),
        train_dataset=prompts,
        processing_class=tokenizer,
        peft_config=lora_config(config, model) if config.lora.enabled else None,  # type: ignore[arg-type]
        rollout_func=rollout,
        callbacks=[timing_log(run_dir / "timing.json", rollout, pool)],
    )
    run_dir.mkdir(parents=True, exist_ok=True)
    config.save(run_dir / "config.yaml")
    return Run(config, trainer, pool, tokenizer, encoding, run_dir, last, rollout)


def train_rl(config: RLConfig, resume: bool = False) -> RLResult:
    """GRPO as configured; with ``resume``, from the run folder's last checkpoint."""
    run = prepare_rl(config, resume)
    return finish_rl(run)


def finish_rl(run: Run) -> RLResult:
    """Train a prepared run to its end and write the run folder."""
    from alphaspace.train.model import read_metadata, write_metadata

    config, trainer, pool, run_dir = run.config, run.trainer, run.pool, run.run_dir
    started = time.monotonic()
    try:
        output = trainer.train(resume_from_checkpoint=run.last_checkpoint)
    finally:
        pool.close()
    seconds = time.monotonic() - started
    final = trainer.model
    if config.lora.enabled:
        final.save_pretrained(run_dir / "adapter")
        final = final.merge_and_unload()
    final.save_pretrained(run_dir)
    run.tokenizer.save_pretrained(run_dir)
    previous = read_metadata(config.checkpoint)
    write_metadata(run_dir, run.encoding, str(previous.get("model", "")), {"rl_from": str(config.checkpoint)})
    history = trainer.state.log_history
    (run_dir / "log_history.json").write_text(json.dumps(history, indent=1))
    stats = vars(pool.stats)
    (run_dir / "reward_stats.json").write_text(json.dumps(stats, indent=1))
    timing = time_split(seconds, run.rollout, pool.stats) | {"step": int(output.global_step)}
    (run_dir / "timing.json").write_text(json.dumps(timing, indent=1))
    plot_rewards(history, run_dir / "reward.png")
    last_terms = {}
    for term in config.rewards:
        values = [row[f"rewards/reward_{term}/mean"] for row in history if f"rewards/reward_{term}/mean" in row]
        if values:
            last_terms[term] = float(values[-1])
    return RLResult(run_dir, int(output.global_step), seconds, last_terms, timing)
