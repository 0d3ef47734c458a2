"""``alphaspace validate``: check every row of a dataset and report violations by kind.

Reads our dataset folders (profile constraints, the task, the answer parses and equals the
``solution``, the prompt decodes back to the scene, the plan's heights, no scene shared by two
splits) and files in the published format (JSON, JSONL or Parquet with ``Object``, ``solution`` and
``Source_Obj`` / ``Target_Obj`` or ``instruction``), for which it counts the plans that break our
physical rules. A malformed row is reported and skipped; the run goes on.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections import Counter, defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from alphaspace import planner, tokens
from alphaspace.dataset import SPLITS, read_info
from alphaspace.errors import AlphaSpaceError, DatasetError
from alphaspace.tasks import Impossible, Task, parse_instruction, profile_violations
from alphaspace.tasks.kinds import get_kind, kind_for_target, plan_violations
from alphaspace.tasks.language import find_point
from alphaspace.world import Action, Plan, Scene, SceneObject, get_profile

PHYSICAL_KINDS = (
    "steps",
    "gripper-sequence",
    "wrong-object",
    "wrong-destination",
    "approach-height",
    "grasp-height",
    "transport-height",
    "transport-below-release",
    "release-too-low",
    "release-too-high",
)


@dataclass
class Report:
    source: str
    format: str
    rows: int = 0
    rows_with_violations: int = 0
    rows_breaking_physics: int = 0
    violations: Counter = field(default_factory=Counter)
    examples: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))
    max_examples: int = 10

    @property
    def ok(self) -> bool:
        return self.rows > 0 and not self.violations

    def add(self, where: str, problems: list[tuple[str, str]]) -> None:
        self.rows += 1
        if not problems:
            return
        self.rows_with_violations += 1
        if any(kind in PHYSICAL_KINDS for kind, _ in problems):
            self.rows_breaking_physics += 1
        for kind in {kind for kind, _ in problems}:
            self.violations[kind] += 1
        for kind, message in problems:
            if len(self.examples[kind]) < self.max_examples:
                self.examples[kind].append(f"{where}: {message}")

    def merge(self, other: Report) -> None:
        self.rows += other.rows
        self.rows_with_violations += other.rows_with_violations
        self.rows_breaking_physics += other.rows_breaking_physics
        self.violations.update(other.violations)
        for kind, found in other.examples.items():
            self.examples[kind].extend(found[: self.max_examples - len(self.examples[kind])])

    def describe(self, examples: int = 5) -> str:
        n = max(self.rows, 1)
        lines = [
            f"{self.source} ({self.format} format): {self.rows} rows checked, "
            f"{self.rows_with_violations} with violations ({100 * self.rows_with_violations / n:.2f}%), "
            f"{self.rows_breaking_physics} plans break the physical rules ({100 * self.rows_breaking_physics / n:.2f}%)"
        ]
        for kind, count in self.violations.most_common():
            lines.append(f"  {kind}: {count} rows ({100 * count / n:.2f}%)")
            lines.extend(f"    {example}" for example in self.examples[kind][:examples])
        if self.ok:
            lines.append("  no violations")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "format": self.format,
            "rows": self.rows,
            "rows_with_violations": self.rows_with_violations,
            "rows_breaking_physics": self.rows_breaking_physics,
            "violations": dict(self.violations),
        }


# ---------------------------------------------------------------------------------------------
# Our format


def check_refusal_row(row: dict[str, Any]) -> list[tuple[str, str]]:
    """Every violation in one row whose answer is a refusal: the request must be one the oracle
    refuses for the row's reason, and the answer that refusal."""
    try:
        scene = Scene.from_json(row["scene"])
        request = Impossible.from_dict(json.loads(row["task"]))
        answer = row["Conversation"][1]["content"]
    except (KeyError, TypeError, ValueError, IndexError) as error:
        return [("malformed-row", f"{type(error).__name__}: {error}")]
    try:
        expected = planner.refuse(scene, request)
        given = tokens.parse_reply(answer)
    except AlphaSpaceError as error:
        return [("parse", str(error))]
    if request.reason != row["refusal"] or given != expected:
        return [("refusal-mismatch", f"the answer is not the oracle's {row['refusal']} refusal of the request")]
    return []


def check_row(row: dict[str, Any]) -> list[tuple[str, str]]:
    """Every violation in one row of our format."""
    if row.get("refusal"):
        return check_refusal_row(row)
    try:
        scene = Scene.from_json(row["scene"])
        task = Task.from_dict(json.loads(row["task"]))
        profile = get_profile(row["profile"])
        messages = row["Conversation"]
        if len(messages) not in (2, 4):
            raise ValueError(f"a conversation of {len(messages)} messages: expected 2, or 4 (a recovery)")
        prompt, answer = (message["content"] for message in messages[:2])
        solution = row["solution"]
    except (KeyError, TypeError, ValueError) as error:
        return [("malformed-row", f"{type(error).__name__}: {error}")]
    problems = [(message.split(":", 1)[0], message) for message in profile_violations(scene, task.kind, profile)]
    try:
        task.check(scene)
    except AlphaSpaceError as error:
        return [*problems, ("task", str(error))]
    source_shape = scene.objects[task.source].shape
    if task.target_cell is not None and not profile.is_free(scene, *task.target_cell, source_shape, task.source):
        problems.append(("move-target-occupied", f"the move target {list(task.target_cell)} is not free"))
    decode = tokens.decode_desk if row["encoding"] == "desk" else tokens.decode_compact
    try:
        decoded, instruction = decode(prompt, scene.profile)
        if sorted(decoded.objects, key=repr) != sorted(scene.objects, key=repr) or instruction != task.instruction:
            problems.append(("prompt-mismatch", "the prompt does not describe the row's scene and instruction"))
    except AlphaSpaceError as error:
        problems.append(("prompt-parse", str(error)))
    try:
        plan = tokens.parse_answer(answer)
    except AlphaSpaceError as error:
        return [*problems, ("parse", str(error))]
    if plan.to_lists() != [list(step) for step in solution]:
        problems.append(("solution-mismatch", "the answer's steps differ from the solution column"))
    if len(messages) == 4:
        problems += check_recovery(row["encoding"], scene, task, messages[2]["content"], messages[3]["content"])
    return problems + plan_violations(scene, task, plan)


def check_recovery(encoding: str, scene: Scene, task: Task, followup: str, answer: str) -> list[tuple[str, str]]:
    """The violations of a recovery conversation's second exchange (``alphaspace.recovery``): the
    follow-up turn is EB's feedback text, then a prompt of the same objects (each colour and shape
    as in the row's scene, wherever they are now) and the same instruction; the answer is a plan of
    the kind for the scene it observed (from the grasp on where it marks the source held)."""
    from alphaspace.evaluation.closed_loop import FEEDBACK_OPENING

    feedback, _, observed_prompt = followup.partition("\n\n")
    if not feedback.startswith(FEEDBACK_OPENING) or not observed_prompt:
        return [("recovery-feedback", "the follow-up turn does not open with EB's feedback text and a blank line")]
    decode = tokens.decode_desk if encoding == "desk" else tokens.decode_compact
    try:
        observed, instruction = decode(observed_prompt, scene.profile)
    except AlphaSpaceError as error:
        return [("recovery-prompt-parse", str(error))]
    identities = sorted((o.color, o.shape) for o in observed.objects)
    if identities != sorted((o.color, o.shape) for o in scene.objects) or instruction != task.instruction:
        return [("recovery-prompt-mismatch", "the follow-up prompt holds other objects or another instruction")]
    try:
        replan = tokens.parse_answer(answer)
    except AlphaSpaceError as error:
        return [("recovery-parse", str(error))]
    order = {(o.color, o.shape): k for k, o in enumerate(observed.objects)}
    objects = tuple(observed.objects[order[(o.color, o.shape)]] for o in scene.objects)  # the row's order
    held = None
    if observed.held is not None:
        grasped = observed.objects[observed.held]
        held = next(k for k, o in enumerate(scene.objects) if (o.color, o.shape) == (grasped.color, grasped.shape))
    return plan_violations(Scene(objects, scene.profile, held), task, replan)


def _check_file(path: str) -> tuple[Report, list[tuple[str, str, int]]]:
    """A report for one Parquet file of our format, and (scene digest, split, row) for the overlap check."""
    split = Path(path).name.split("-", 1)[0]
    report = Report(path, "alphaspace")
    digests = []
    number = 0
    for batch in pq.ParquetFile(path).iter_batches(batch_size=1_000):
        for row in batch.to_pylist():
            report.add(f"{Path(path).name} row {number}", check_row(row))
            digest = hashlib.blake2b(str(row.get("scene")).encode(), digest_size=12).hexdigest()
            digests.append((digest, split, number))
            number += 1
    return report, digests


def validate_dataset(path: Path, workers: int | None = None) -> Report:
    info = read_info(path)
    files = [str(f) for split in SPLITS for f in sorted((Path(path) / "data").glob(f"{split}-*.parquet"))]
    if not files:
        raise DatasetError(f"{path} has no data/*.parquet files")
    report = Report(str(path), "alphaspace")
    seen: dict[str, str] = {}
    workers = max(1, min(workers or os.cpu_count() or 1, len(files)))
    if workers == 1:
        results: Iterator[tuple[Report, list[tuple[str, str, int]]]] = map(_check_file, files)
        for part, digests in results:
            _merge_file(report, part, digests, seen)
    else:
        with get_context("fork" if hasattr(os, "fork") else "spawn").Pool(workers) as pool:
            for part, digests in pool.imap(_check_file, files):
                _merge_file(report, part, digests, seen)
    expected = info.get("stats", {}).get("samples")
    if expected is not None and expected != report.rows:
        report.violations["row-count"] += 1
        report.examples["row-count"].append(
            f"dataset_info.json records {expected} samples, the files hold {report.rows}"
        )
    return report


def _merge_file(report: Report, part: Report, digests: list[tuple[str, str, int]], seen: dict[str, str]) -> None:
    report.merge(part)
    for digest, split, number in digests:
        other = seen.setdefault(digest, split)
        if other != split:
            report.violations["split-overlap"] += 1
            if len(report.examples["split-overlap"]) < report.max_examples:
                report.examples["split-overlap"].append(f"{split} row {number}: its scene is also in {other}")


# ---------------------------------------------------------------------------------------------
# The published format


def _load_json_field(value: Any) -> Any:
    return json.loads(value) if isinstance(value, str) else value


def published_scene(objects: Any) -> Scene:
    """A scene from the published ``Object`` field: a list of ``{"color-shape": [x, y, height]}``."""
    items = _load_json_field(objects)
    if not isinstance(items, list):
        raise DatasetError(f"Object must be a list of one-key mappings, got {type(items).__name__}")
    result = []
    for item in items:
        if not isinstance(item, dict) or len(item) != 1:
            raise DatasetError(f"each Object entry must be a one-key mapping, got {item!r}")
        ((key, values),) = item.items()
        color, _, shape = str(key).partition("-")
        if not isinstance(values, list) or len(values) != 3:
            raise DatasetError(f"the {key} must map to [x, y, height], got {values!r}")
        result.append(SceneObject(color, shape.replace("_", " "), *values))
    return Scene(tuple(result), "paper")


_CELLS = re.compile(r"<\|(\d+)-(\d+)\|><\|local-(\d+)-(\d+)\|>")
_TOKENS = re.compile(r"<\|([a-z]+)\|><\|([a-z ]+)\|>")


def published_reference(obj: SceneObject | None, cell: tuple[int, int] | None = None) -> list[dict[str, Any]]:
    """``Source_Obj`` / ``Target_Obj`` as the published generator writes them: a one-element list of
    ``{"<|color|><|shape|>": ["<|r-c|><|local-i-j|>", height]}``; for a move to a free ``cell`` (which
    the published generator never writes), ``{"<|empty|>": [cell tokens, 0]}``."""
    if obj is None:
        assert cell is not None
        return [{tokens.EMPTY_TOKEN: [tokens.cell_tokens(*cell), 0]}]  # our extension
    return [{f"<|{obj.color}|><|{obj.shape}|>": [tokens.cell_tokens(obj.x, obj.y), obj.height]}]


def _listed(value: Any) -> Any:
    """A ``Source_Obj`` / ``Target_Obj`` value with a JSON list read (a plain label stays text)."""
    return _load_json_field(value) if isinstance(value, str) and value.strip().startswith("[") else value


def _resolve_reference(scene: Scene, value: Any, column: str) -> int | None:
    """The object ``value`` (a ``Source_Obj`` / ``Target_Obj`` entry, ``_listed``) names: by its
    tokens, cell and height in the published layout, by its key or name in a plain label; None for
    ``<|empty|>``."""
    if isinstance(value, list):
        if len(value) != 1 or not isinstance(value[0], dict) or len(value[0]) != 1:
            raise DatasetError(f"{column} must be a one-element list of one-key mappings, got {value!r}")
        ((key, where),) = value[0].items()
        if not isinstance(where, list | tuple) or len(where) != 2:
            raise DatasetError(f"{column}: {key} must map to [cell tokens, height], got {where!r}")
        cells, height = _CELLS.fullmatch(str(where[0])), where[1]
        if cells is None or not isinstance(height, int):
            raise DatasetError(f"{column}: {key} must map to ['<|r-c|><|local-i-j|>', height], got {where!r}")
        r, c, i, j = (int(v) for v in cells.groups())
        x, y = 4 * r + i, 4 * c + j
        if key == tokens.EMPTY_TOKEN:
            return None
        named = _TOKENS.fullmatch(str(key))
        if named is None:
            raise DatasetError(f"{column}: {key!r} is not <|color|><|shape|>")
        for index, obj in enumerate(scene.objects):
            if (obj.color, obj.shape, obj.x, obj.y, obj.height) == (*named.groups(), x, y, height):
                return index
        raise DatasetError(f"{column}: no {named[1]} {named[2]} of height {height} at [{x}, {y}] in Object")
    label = str(value).strip().lower()
    names = [(obj.key, obj.name, f"<|{obj.color}|><|{obj.shape}|>") for obj in scene.objects]
    found = [i for i, labels in enumerate(names) if label in labels]
    if len(found) != 1:
        raise DatasetError(f"{column}: {len(found)} objects in the scene match {label!r}, not one")
    return found[0]


def published_task(scene: Scene, row: dict[str, Any]) -> Task:
    """The task of a published row: the source and the target object from ``Source_Obj`` and
    ``Target_Obj`` (or, without them, from the instruction). A move names its point in the
    instruction (``Move the silver cube to [98, 96, 22]``: x, y and the height of what stands there;
    the published generator's ``Target_Obj`` is then the object at that point)."""
    source, target = row.get("Source_Obj"), row.get("Target_Obj")
    instruction = str(row.get("instruction", ""))
    if source is None or target is None:
        return parse_instruction(scene, instruction)
    source_index = _resolve_reference(scene, _listed(source), "Source_Obj")
    if source_index is None:
        raise DatasetError("Source_Obj names no object")
    point = find_point(instruction)  # a move names its point; place and stack name none
    target_value = _listed(target)
    if isinstance(target_value, list) and len(target_value) == 2 and all(isinstance(v, int) for v in target_value):
        point, target_index = (target_value[0], target_value[1]), None  # a plain [x, y] target
    else:
        target_index = _resolve_reference(scene, target_value, "Target_Obj")
    if point is not None:
        task = Task(kind_for_target("point"), source_index, target_cell=point, instruction=instruction)
    elif target_index is None:
        raise DatasetError(f"Target_Obj names no object and the instruction {instruction!r} names no point")
    else:
        kind = kind_for_target("container" if scene.objects[target_index].is_container else "object")
        task = Task(kind, source_index, target_index, instruction=instruction)
    task.check(scene)
    return task


def check_published_row(row: dict[str, Any]) -> list[tuple[str, str]]:
    try:
        scene = published_scene(row["Object"])
        task = published_task(scene, row)
        solution = _load_json_field(row["solution"])
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as error:
        return [("malformed-row", f"{type(error).__name__}: {error}")]
    try:
        plan = Plan(tuple(Action.from_list(list(step)) for step in solution))
    except (TypeError, ValueError) as error:
        return [("out-of-range", str(error))]
    problems = [(message.split(":", 1)[0], message) for message in get_profile("paper").violations(scene)]
    if task.target_cell is not None:  # a point target (move)
        paper = get_profile("paper")
        if not paper.is_free(scene, *task.target_cell, scene.objects[task.source].shape, task.source):
            problems.append(("move-target-occupied", f"the move target {list(task.target_cell)} is on another object"))
    conversation = row.get("Conversation")
    if conversation:
        messages = _load_json_field(conversation)
        answers = [m.get("content", "") for m in messages if isinstance(m, dict) and m.get("role") == "assistant"]
        if answers:
            try:
                parsed = tokens.parse_answer(answers[-1])
                if parsed.actions != plan.actions:
                    problems.append(("solution-mismatch", "the answer's steps differ from the solution column"))
            except AlphaSpaceError as error:
                problems.append(("parse", str(error)))
    return problems + get_kind(task.kind).violations(scene, task, plan)


def read_published(path: Path) -> Iterator[dict[str, Any]]:
    """Rows of a published-format JSON (a list, or {"data": [...]}), JSONL or Parquet file."""
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        for batch in pq.ParquetFile(path).iter_batches(batch_size=1_000):
            yield from batch.to_pylist()
    elif suffix == ".jsonl":
        with path.open() as handle:
            for number, line in enumerate(handle, 1):
                if line.strip():
                    try:
                        yield json.loads(line)
                    except json.JSONDecodeError as error:
                        yield {"__error__": f"line {number} is not JSON: {error}"}
    elif suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise DatasetError(f"{path} is not valid JSON: {error}") from None
        if isinstance(data, dict):
            data = data.get("data", data.get("rows"))
        if not isinstance(data, list):
            raise DatasetError(f"{path} must hold a list of rows (or {{'data': [...]}})")
        yield from data
    else:
        raise DatasetError(f"{path}: expected a dataset folder or a .json, .jsonl or .parquet file")


def validate_published(path: Path, limit: int | None = None) -> Report:
    report = Report(str(path), "published")
    for number, row in enumerate(read_published(path)):
        if limit is not None and number >= limit:
            break
        if not isinstance(row, dict) or "__error__" in row:
            message = row.get("__error__", "not a mapping") if isinstance(row, dict) else "not a mapping"
            report.add(f"row {number}", [("malformed-row", message)])
            continue
        report.add(f"row {number}", check_published_row(row))
    return report


def validate_path(path: Path, limit: int | None = None, workers: int | None = None) -> Report:
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path} does not exist")
    if path.is_dir():
        if limit is not None:
            raise DatasetError("--limit applies to published-format files, not dataset folders")
        return validate_dataset(path, workers)
    return validate_published(path, limit)


def published_row(row: dict[str, Any]) -> dict[str, Any]:
    """One of our dataset rows in the published generator's exact layout (REFERENCE: ``Source_Obj``
    and ``Target_Obj`` token-keyed one-entry lists, ``Object`` keyed ``color-shape``), our columns
    dropped. A move's ``Target_Obj`` is the object standing at its point, or ``<|empty|>`` there."""
    scene = Scene.from_json(row["scene"])
    task = Task.from_dict(json.loads(row["task"]))
    if task.target_cell is not None:  # a point target (move)
        standing = [o for o in scene.objects if (o.x, o.y) == task.target_cell]
        target = published_reference(standing[0] if standing else None, task.target_cell)
    else:
        assert task.target is not None
        target = published_reference(scene.objects[task.target])
    return {
        "Source_Obj": published_reference(scene.objects[task.source]),
        "Target_Obj": target,
        "Thinking": row["Thinking"],
        "Object": [{o.key: [o.x, o.y, o.height]} for o in scene.objects],
        "instruction": row["instruction"],
        "solution": row["solution"],
        "Conversation": row["Conversation"],
    }


def write_published(rows: list[dict[str, Any]], path: Path) -> None:
    """Rows of our format as a published-format JSONL file (``published_row``), written atomically;
    refusals are left out (the published format has none)."""
    temporary = path.with_name(path.name + ".partial")
    with temporary.open("w") as handle:
        for row in rows:
            if row.get("refusal"):
                continue
            handle.write(json.dumps(published_row(row)) + "\n")
    os.replace(temporary, path)
