"""``ModelPolicy``: a trained checkpoint. The prompt comes from the same encoder as in training (the
checkpoint records its encoding), the model answers greedily, ``tokens.parse_answer`` reads the plan.
With ``constrained=True`` (the default) decoding follows the answer grammar, so every answer parses;
``constrained=False`` measures the raw rate. With ``grounded=True`` (the default, with the grammar) the
grammar is narrowed to each scene: the reasoning's tallest, source and target lines quote the scene's
own lines and a relative reference's choice follows from the quoted values
(``decoding.AnswerGrammar.grounded``); ``grounded=False`` keeps the reasoning free, to measure what the
model writes on its own. It takes any instruction text, not only our phrasings: an episode's second
item may be a ``Task`` or the instruction itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from alphaspace import planner, tokens
from alphaspace.policies.base import Request, instruction_of
from alphaspace.tasks import Task, kind_named_by
from alphaspace.tasks.kinds import get_kind
from alphaspace.tasks.schema import PICK_AND_PLACE, PlanSchema
from alphaspace.world import Plan, Refusal, Scene


class ModelPolicy:
    """A checkpoint folder written by ``alphaspace train`` (or any causal LM with the semantic
    vocabulary, given its ``encoding``).

    ``backend``: ``fast`` (our greedy Qwen2 decoder; float32 Qwen2 models), ``generate`` (Hugging Face
    ``generate`` with the grammar as a logits processor; any model), or ``auto``.
    """

    def __init__(
        self,
        checkpoint: Path | str,
        constrained: bool = True,
        encoding: str | None = None,
        max_new_tokens: int = 1536,
        batch_size: int = 32,
        backend: str = "auto",
        threads: int | None = None,
        device: str = "cpu",
        grounded: bool = True,
        free_unsupported: bool = False,
    ) -> None:
        import torch
        from transformers import AutoModelForCausalLM

        from alphaspace.decoding import Qwen2Decoder
        from alphaspace.train.model import CheckpointError, check_semantic_tokens, read_metadata
        from alphaspace.train.tokenizer import load_tokenizer

        path = Path(checkpoint)
        if not (path / "config.json").is_file():
            raise CheckpointError(f"{path} is not a model checkpoint (no config.json)")
        if backend not in ("auto", "fast", "generate"):
            raise ValueError(f"backend must be auto, fast or generate, got {backend!r}")
        if threads:
            torch.set_num_threads(threads)
        self.name = f"model:{path.name}"
        metadata = read_metadata(path)
        # An older format first: its checkpoints also lack the newer semantic tokens (format 5's, the yaw).
        mismatch = tokens.format_mismatch(metadata.get("format_version"))
        if mismatch:
            raise CheckpointError(f"{path} was trained on {mismatch}: retrain it on a new dataset")
        self.tokenizer = load_tokenizer(path)
        check_semantic_tokens(self.tokenizer, f"checkpoint {path}")
        self.encoding = encoding or metadata.get("encoding") or ""
        if self.encoding not in tokens.ENCODINGS:
            raise CheckpointError(
                f"{path} records no prompt encoding; pass encoding= one of {', '.join(tokens.ENCODINGS)}"
            )
        if metadata.get("encoding") and encoding and encoding != metadata["encoding"]:
            raise CheckpointError(f"{path} was trained on the {metadata['encoding']!r} encoding, not {encoding!r}")
        self.model = AutoModelForCausalLM.from_pretrained(path).to(device).eval()
        rows = self.model.get_input_embeddings().weight.shape[0]
        if rows < len(self.tokenizer):
            raise CheckpointError(f"{path}: the model has {rows} embedding rows for {len(self.tokenizer)} tokens")
        self.device = device
        self.constrained = constrained
        self.grounded = grounded
        self.max_new_tokens = max_new_tokens
        self.batch_size = batch_size
        self.pad_id = (
            self.tokenizer.pad_token_id if self.tokenizer.pad_token_id is not None else self.tokenizer.eos_token_id
        )
        self.eos_ids = {int(self.tokenizer.eos_token_id)}
        self.prefill = chat_prefill(self.tokenizer)
        self.free_unsupported = free_unsupported
        self._grammars: dict[PlanSchema, Any] = {}  # by the plan schema (``schema_grammar``)
        self.grammar = self.schema_grammar(PICK_AND_PLACE, check=constrained)
        fast_ok = self.model.config.model_type in Qwen2Decoder.SUPPORTED and self.model.dtype == torch.float32
        fast_ok = fast_ok and device == "cpu"
        if backend == "fast" and not fast_ok:
            raise ValueError("backend 'fast' needs a float32 Qwen2 model on the CPU")
        self.decoder = Qwen2Decoder(self.model) if backend == "fast" or (backend == "auto" and fast_ok) else None
        if self.decoder is not None:
            self.decoder.reference = self._example_answers()

    def _example_answers(self) -> list[int]:
        """Tokens of the oracle's answers to fixed episodes of each kind, named directly and relatively:
        the drafts for the format's fixed phrases (they only speed decoding up; the output stays the
        model's greedy one)."""
        import random

        from alphaspace.tasks import TASK_KINDS, sample_episode, sample_spatial_episode
        from alphaspace.tasks.refusals import sample_impossible
        from alphaspace.world import REFUSAL_REASONS, get_profile

        rng = random.Random(0)
        ids: list[int] = []
        profile = get_profile("default")
        examples = [sample_episode(rng, kind, profile) for kind in TASK_KINDS]
        examples += [sample_spatial_episode(rng, kind, profile) for kind in TASK_KINDS]  # resolutions too
        answers = [planner.plan(scene, task) for scene, task in examples]
        answers += [planner.refuse(*sample_impossible(rng, profile, reason)) for reason in REFUSAL_REASONS]
        for answer in answers:
            text = tokens.encode_answer(answer)
            ids += self.tokenizer(text, add_special_tokens=False)["input_ids"] + sorted(self.eos_ids)
        return ids

    def chat_prompt_ids(self, prompt: str) -> list[int]:
        """The token ids decoding starts from: ``prompt`` as the one user message of the checkpoint's
        chat template, with its generation prompt."""
        return prompt_token_ids(self.tokenizer, prompt)

    def prompt_ids(self, scene: Scene, task: Task | str) -> list[int]:
        return self.chat_prompt_ids(tokens.encode_prompt(scene, instruction_of(task), self.encoding))

    def grammar_for(self, scene: Scene, task: Task | str) -> Any:
        """The grammar one episode is decoded with: None (unconstrained), the answer grammar, or the
        answer grammar grounded in the scene (its objects' lines, and the point the task names). A
        ``Task`` is decoded with its kind's plan schema (``TaskKind.schema``); an instruction alone
        with the schema of the kind whose fixture it names ("... into the shape sorter": the sort's,
        ``tasks.kind_named_by``), else the pick and place's; from the grasp on where the scene marks
        an object in the gripper (``schema_for``). A schema the grounded header cannot ground
        (``PlanSchema.grounds``) is decoded by the answer grammar of its step count."""
        if not self.constrained:
            return None
        grammar = self.schema_grammar(schema_for(task, scene))
        if not self.grounded or not grammar.schema.grounds:  # a schema the header cannot ground: its steps' count
            return grammar
        return grounded_in(grammar, scene, instruction_of(task))

    def schema_grammar(self, schema: PlanSchema, check: bool = True) -> Any:
        """The answer grammar for plans of ``schema`` (made once), its reasoning budget leaving room
        for that many steps: the steps may take one token per symbol, and a grounded header may write
        more once the budget is spent (``steps_reserve``), so that every answer completes."""
        if schema not in self._grammars:
            from alphaspace.decoding import AnswerGrammar

            reserve = steps_reserve(self.grounded, schema.count, schema)
            if check and self.max_new_tokens <= reserve:
                raise ValueError(f"max_new_tokens must exceed the {reserve} tokens {schema.count} steps may need")
            self._grammars[schema] = AnswerGrammar(
                self.tokenizer,
                self.prefill,
                reasoning_budget=max(1, self.max_new_tokens - reserve),
                free_unsupported=self.free_unsupported,
                schema=schema,
            )
        return self._grammars[schema]

    def answer_batch(self, episodes: Sequence[Request]) -> list[str]:
        """The raw answer texts (prefill included), in batches of ``batch_size``."""
        answers: list[str] = []
        for start in range(0, len(episodes), self.batch_size):
            batch = episodes[start : start + self.batch_size]
            prompts = [self.prompt_ids(scene, task) for scene, task in batch]
            grammars = [self.grammar_for(scene, task) for scene, task in batch]
            answers += [self.decode(ids) for ids in self.generate_ids(prompts, grammars)]
        return answers

    def answer_conversations(
        self, conversations: Sequence[tuple[list[dict[str, str]], Scene, Task | str]]
    ) -> list[str]:
        """The raw answer texts for conversations that end in a user turn (the closed loop's history,
        ``alphaspace.recovery.followup_prompt``), each decoded under the grammar of its scene (the
        one its last turn observed) and task. A conversation too long for the model's context with
        room for an answer as long as its longest one so far is asked as its last turn's scene
        alone (``prompt_ids``)."""
        context = int(getattr(self.model.config, "max_position_embeddings", 0) or 0)
        answers: list[str] = []
        for start in range(0, len(conversations), self.batch_size):
            batch = conversations[start : start + self.batch_size]
            prompts = []
            for messages, scene, task in batch:
                text = self.tokenizer.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
                ids = list(self.tokenizer(text, add_special_tokens=False)["input_ids"])
                said = [m["content"] for m in messages if m["role"] == "assistant"]
                room = max((len(self.tokenizer(a, add_special_tokens=False)["input_ids"]) for a in said), default=0)
                if context and len(ids) + room + ANSWER_MARGIN > context:
                    ids = self.prompt_ids(scene, task)
                prompts.append(ids)
            grammars = [self.grammar_for(scene, task) for _, scene, task in batch]
            answers += [self.decode(ids) for ids in self.generate_ids(prompts, grammars)]
        return answers

    def decode(self, ids: Sequence[int]) -> str:
        """An answer's text from its generated ids, the prefilled part (e.g. ``<think>``) included."""
        return self.prefill + self.tokenizer.decode(
            list(ids), skip_special_tokens=True, clean_up_tokenization_spaces=False
        )

    def generate_ids(
        self,
        prompts: list[list[int]],
        grammars: Sequence[Any],
        max_new_tokens: Sequence[int] | None = None,
        sampling: Sequence[Any] | None = None,
    ) -> list[list[int]]:
        """The generated ids for ``prompts`` decoded together, each with its grammar (None:
        unconstrained), its token limit (default ``max_new_tokens``) and its ``decoding.Sampler``
        (None: greedy; sampling needs the fast decoder)."""
        limits = list(max_new_tokens) if max_new_tokens is not None else [self.max_new_tokens] * len(prompts)
        rows: Any = grammars if any(g is not None for g in grammars) else None
        if self.decoder is not None:
            return self.decoder.generate(prompts, limits, self.eos_ids, self.pad_id, rows, sampling)
        if sampling is not None and any(s is not None for s in sampling):
            raise ValueError("sampling needs the fast decoder (backend 'fast'); 'generate' decodes greedily")
        results = self._hf_generate(prompts, rows, max(limits))
        return [row[:limit] for row, limit in zip(results, limits, strict=True)]

    def _hf_generate(self, prompts: list[list[int]], grammar: Any, max_new_tokens: int) -> list[list[int]]:
        import torch
        from transformers import LogitsProcessorList

        from alphaspace.decoding import GrammarLogitsProcessor

        longest = max(len(p) for p in prompts)
        ids = torch.tensor([[self.pad_id] * (longest - len(p)) + p for p in prompts], device=self.device)
        mask = torch.tensor([[0] * (longest - len(p)) + [1] * len(p) for p in prompts], device=self.device)
        processors = LogitsProcessorList([GrammarLogitsProcessor(grammar, longest)] if grammar is not None else [])
        with torch.inference_mode():
            output = self.model.generate(
                input_ids=ids,
                attention_mask=mask,
                max_new_tokens=max_new_tokens,
                do_sample=False,
                logits_processor=processors,
                eos_token_id=sorted(self.eos_ids),
                pad_token_id=self.pad_id,
            )
        results = []
        for row in output[:, longest:].tolist():
            cut = next((i for i, t in enumerate(row) if t in self.eos_ids), len(row))
            results.append(row[:cut])
        return results

    def plan(self, scene: Scene, task: Task | str) -> Plan | Refusal:
        return self.plan_batch([(scene, task)])[0]

    def plan_batch(self, episodes: Sequence[Request]) -> list[Plan | Refusal]:
        """A plan or a refusal for every episode; ``ParseError`` on an answer that does not parse
        (only possible with ``constrained=False``)."""
        return [tokens.parse_reply(text) for text in self.answer_batch(episodes)]


ANSWER_MARGIN = 64  # tokens beyond the longest answer so far that a conversation leaves for the next


def render_prompt(tokenizer: Any, prompt: str) -> str:
    """``prompt`` as the one user message of the tokenizer's chat template, with its generation prompt."""
    return tokenizer.apply_chat_template(
        [{"role": "user", "content": prompt}], tokenize=False, add_generation_prompt=True
    )


def prompt_token_ids(tokenizer: Any, prompt: str) -> list[int]:
    """The token ids of ``render_prompt``: what decoding starts from."""
    return list(tokenizer(render_prompt(tokenizer, prompt), add_special_tokens=False)["input_ids"])


def chat_prefill(tokenizer: Any) -> str:
    """What the chat template's generation prompt already writes of the answer (e.g. ``<think>\\n``)."""
    marker = "\x00prompt\x00"
    text = render_prompt(tokenizer, marker)
    tail = text[text.rindex(marker) + len(marker) :]
    return tail[tail.index("<think>") :] if "<think>" in tail else ""


def schema_for(task: Task | str, scene: Scene | None = None) -> PlanSchema:
    """The plan schema an episode is decoded with: its kind's, or for words alone the kind's whose
    fixture they name, else the pick and place's; from the grasp on (``PlanSchema.from_grasp``)
    where ``scene`` marks an object in the gripper (``Scene.held``), which the plan then carries."""
    if isinstance(task, Task):
        schema = get_kind(task.kind).schema
    else:
        named = kind_named_by(task if isinstance(task, str) else instruction_of(task))
        schema = get_kind(named).schema if named is not None else PICK_AND_PLACE
    return schema.from_grasp() if scene is not None and scene.held is not None else schema


def grounded_in(grammar: Any, scene: Scene, instruction: str) -> Any:
    """``grammar`` grounded in ``scene`` (its objects' compact lines) and the point ``instruction`` names."""
    lines = tokens.scene_lines(scene)
    return grammar.grounded(lines, tokens.named_point_line(instruction), instruction)


def steps_reserve(grounded: bool = True, steps: int = tokens.STEP_COUNT, schema: PlanSchema = PICK_AND_PLACE) -> int:
    """The tokens an answer's budget keeps for ``steps`` steps (one per symbol, the longest steps the
    grammar allows) and, grounded, for what the header of plans of ``schema`` may write once the
    reasoning's budget is spent (``grounding.header_overrun``)."""
    from alphaspace.decoding import symbols
    from alphaspace.decoding.grounding import header_overrun

    longest = "\n\n" + "\n".join(
        f'Step {k}: ["<|24-24|>", "<|local-3-3|>", 100, 120, 120, 120, 1]' for k in range(1, steps + 1)
    )
    return len(symbols(longest)) + 1 + (header_overrun(schema) if grounded else 0)
