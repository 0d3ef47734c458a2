"""Policies, the answer grammar, constrained decoding and the fast decoder (random tiny models)."""

import re

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from alphaspace import planner, tokens
from alphaspace.decoding import AnswerGrammar, Qwen2Decoder, evaluate, pending_value
from alphaspace.errors import ParseError
from alphaspace.policies import ModelPolicy, OraclePolicy, Policy
from alphaspace.policies.model import chat_prefill
from alphaspace.tasks.language import describe, name_phrases
from alphaspace.tasks.schema import PICK_AND_PLACE
from alphaspace.train.model import CheckpointError
from alphaspace.world import COLORS, REFUSAL_REASONS, Plan, Refusal
from train_helpers import episodes, tiny_checkpoint


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("model") / "tiny")


def _walk(grammar, tokenizer, text):
    state = grammar.start
    for token_id in tokenizer(text, add_special_tokens=False)["input_ids"]:
        if token_id not in grammar.allowed(state):
            return None
        state = grammar.advance(state, token_id)
    return state


def test_oracle_policy_is_the_planner():
    policy = OraclePolicy()
    assert isinstance(policy, Policy)
    for scene, task in episodes(6):
        assert policy.plan(scene, task) == planner.plan(scene, task)


def test_grammar_accepts_every_oracle_answer(grammar, tokenizer):
    for scene, task in episodes(30, seed=3):
        state = _walk(grammar, tokenizer, tokens.encode_answer(planner.plan(scene, task)))
        assert state is not None and grammar.is_final(state)
        assert grammar.allowed(state) == [tokenizer.eos_token_id]


@pytest.mark.parametrize(
    "bad",
    [
        'Step 1: ["<|1-2|>", "<|local-0-0|>", 101, 0, 60, 90, 1]',  # Z above 100
        'Step 1: ["<|1-2|>", "<|local-0-0|>", 10, 121, 60, 90, 1]',  # rotation above 120
        'Step 1: ["<|1-2|>", "<|local-0-0|>", 10, 0, 60, 90, 2]',  # gripper not 0/1
        'Step 1: ["<|local-0-0|>", "<|1-2|>", 10, 0, 60, 90, 1]',  # fields swapped
        'Step 2: ["<|1-2|>", "<|local-0-0|>", 10, 0, 60, 90, 1]',  # wrong step number
        'Step 1: ["<|1-2|>", "<|local-0-0|>", 010, 0, 60, 90, 1]',  # leading zero
    ],
)
def test_grammar_rejects_what_the_parser_would(grammar, tokenizer, bad):
    assert _walk(grammar, tokenizer, "<think>\nx\n</think>\n\n" + bad) is None


def _grounded(grammar, scene, task):
    lines = [tokens.compact_line(obj) for obj in scene.objects]
    return grammar.grounded(lines, tokens.named_point_line(task.instruction), task.instruction)


def test_grounded_grammar_accepts_every_oracle_answer(grammar, tokenizer):
    for scene, task in episodes(30, seed=3):
        grounded = _grounded(grammar, scene, task)
        state = _walk(grounded, tokenizer, tokens.encode_answer(planner.plan(scene, task)))
        assert state is not None and grounded.is_final(state)
        assert grounded.allowed(state) == [tokenizer.eos_token_id]
    # The ungrounded grammar's masks are untouched by the grounded copies.
    scene, task = episodes(1, seed=3)[0]
    assert grammar.is_final(_walk(grammar, tokenizer, tokens.encode_answer(planner.plan(scene, task))))


def test_a_scene_with_the_source_held_is_decoded_from_the_grasp_on(tokenizer):
    """Where the prompt marks the source in the gripper, the grammar a model decodes with
    (``schema_for``) is the kind's steps after the grasp: it takes the oracle's continuation, for
    every kind, and refuses the whole plan, whose first step would open the fingers."""
    import dataclasses

    from alphaspace.evaluation.suites import load_suite
    from alphaspace.policies.model import grounded_in, schema_for

    grammars = {}
    for name in ("standard-900", "sort-300", "wipe-300"):
        for episode in load_suite(name, limit=6).episodes:
            task = episode.task
            held = dataclasses.replace(episode.scene, held=task.source)
            schema = schema_for(task, held)
            assert schema == schema_for(task).from_grasp() and schema_for(task, episode.scene) == schema_for(task)
            grammar = grammars.setdefault(schema, AnswerGrammar(tokenizer, reasoning_budget=4000, schema=schema))
            grounded = grounded_in(grammar, held, task.instruction)
            going_on = planner.plan(held, task)
            assert len(going_on.actions) == schema.count and going_on.reasoning.endswith(
                f"Held: the {held.objects[task.source].name}"
            )
            state = _walk(grounded, tokenizer, tokens.encode_answer(going_on))
            assert state is not None and grounded.is_final(state), task.instruction
            whole = planner.plan(episode.scene, task)
            assert not grounded.is_final(_walk(grounded, tokenizer, tokens.encode_answer(whole)) or grounded.start)


def test_grounded_grammar_accepts_the_oracle_answers_to_natural_wordings(grammar, tokenizer):
    """Names without "the", directions after the noun, other direction words, goals and "it"."""
    from alphaspace.evaluation.suites import load_suite

    for episode in load_suite("natural-900").episodes[::15]:
        grounded = _grounded(grammar, episode.scene, episode.task)
        state = _walk(grounded, tokenizer, tokens.encode_answer(planner.plan(episode.scene, episode.task)))
        assert state is not None and grounded.is_final(state), episode.task.instruction


def test_grounded_masks_shared_between_steps_equal_the_per_state_ones(tokenizer):
    shared = AnswerGrammar(tokenizer, reasoning_budget=4000)
    per_state = AnswerGrammar(tokenizer, reasoning_budget=4000)
    assert shared.digits_alone
    per_state.digits_alone = False  # what a tokenizer with tokens like ", 1" gets
    for scene, task in episodes(6, seed=8):
        one, other = _grounded(shared, scene, task), _grounded(per_state, scene, task)
        state_one, state_other = one.start, other.start
        for token_id in tokenizer(tokens.encode_answer(planner.plan(scene, task)), add_special_tokens=False)[
            "input_ids"
        ]:
            assert one.allowed(state_one) == other.allowed(state_other)
            state_one, state_other = one.advance(state_one, token_id), other.advance(state_other, token_id)
        assert one.is_final(state_one) and other.is_final(state_other)


def _lines(answer: str) -> list[str]:
    return answer.split("\n")


def _edits(scene, task):
    """Answers that break one grounding rule each, by the rule."""
    answer = tokens.encode_answer(planner.plan(scene, task))
    lines = _lines(answer)
    # "Source, the red cube: <line>" (or "Source: <line>" after a resolution) -> "Source"
    at = {line.split(":")[0].split(" =")[0].split(",")[0]: k for k, line in enumerate(lines)}
    source_line = lines[at["Source"]].split(": ", 1)[1]
    height = source_line.rsplit(" ", 1)[1]
    wrong_height = source_line.rsplit(" ", 1)[0] + f" {int(height) % 30 + 1}"
    safe = lines[at["Safe Z"]].rsplit(" = ", 1)
    step1 = lines[at["Step 1"]]
    z = step1.split(", ")[2]
    sums = lines[at["Grasp Z"]] + lines[at["Safe Z"]] + lines[at["Release Z"]]
    free_z = next(v for v in range(101) if str(v) not in sums)
    grasp_z = lines[at["Grasp Z"]].rsplit(" = ", 1)[1]
    color = scene.objects[task.source].color
    absent = "<|" + next(c for c in COLORS if all(o.color != c for o in scene.objects)) + "|>"
    target = at["Target"]
    edits = {
        "a height copied from another line": answer.replace(source_line, wrong_height),
        "an object that is not in the scene": answer.replace(source_line, source_line.replace(f"<|{color}|>", absent)),
        "the source as the target": "\n".join(
            [*lines[:target], lines[target].split(": ")[0] + ": " + source_line, *lines[target + 1 :]]
        ),
        "a sum with the wrong value": answer.replace(lines[at["Safe Z"]], f"{safe[0]} = {int(safe[1]) + 1}"),
        "a step Z the reasoning did not compute": answer.replace(step1, step1.replace(f", {z}, ", f", {free_z}, ", 1)),
        # Step 1 carries at the safe Z; the grasp's height there would sweep through the objects.
        "a step Z from another height line": answer.replace(step1, step1.replace(f", {z}, ", f", {grasp_z}, ", 1)),
        "a step cell no line cited": answer.replace(step1, step1.replace(step1.split('"')[1], "<|24-24|>", 1))
        if "<|24-24|>" not in answer
        else answer.replace(step1, step1.replace(step1.split('"')[1], "<|0-0|>", 1)),
        # The pick and place never turns the gripper, and opens and closes it at its own steps.
        "a rotation the skill does not turn to": answer.replace(step1, step1.replace(", 0, 60, 90, ", ", 1, 60, 90, ")),
        "the gripper closed before the grasp": answer.replace(step1, step1[: -len("1]")] + "0]"),
    }
    # The grasp at the target's cell, the release at the source's: cells the reasoning cited.
    cell = {k: lines[at[f"Step {k}"]].split('"')[1:4] for k in (1, 7)}
    if cell[1] != cell[7]:
        swap = {1: 7, 7: 1}
        for k in (1, 7):
            step = lines[at[f"Step {k}"]]
            edits[f"step {k} at the {'target' if k == 1 else 'source'}'s cell"] = answer.replace(
                step, step.replace('"'.join(cell[k]), '"'.join(cell[swap[k]]), 1)
            )
    # The copied phrase ("Source, the red cube: ") followed by a line it does not describe.
    head = lines[at["Source"]].partition(": ")[0]
    if ", " in head:
        said = describe(head.split(", ", 1)[1])
        other = next((o for o in scene.objects if not said.fits(o.shape, o.color)), None)
        if other is not None:
            edits["a line the copied phrase does not describe"] = answer.replace(
                lines[at["Source"]], f"{head}: {tokens.compact_line(other)}"
            )
    # A grasp height from another height, its sum right.
    source_height = int(height)
    other_height = source_height % 30 + 1
    low = min(1, other_height - 1)
    edits["a grasp height from another object's"] = answer.replace(
        lines[at["Grasp Z"]], f"Grasp Z = max({other_height} - 5, {low}) = {max(other_height - 5, low)}"
    )
    shorter = [o for o in scene.objects if o.height < max(p.height for p in scene.objects)]
    if shorter:
        edits["a tallest that is not the tallest"] = answer.replace(
            lines[at["Tallest"]], f"Tallest: {tokens.compact_line(shorter[0])}"
        )
    return edits


def test_grounded_grammar_rejects_answers_that_contradict_the_scene_or_themselves(grammar, tokenizer):
    rules = set()
    for scene, task in episodes(9, seed=21):
        grounded = _grounded(grammar, scene, task)
        for rule, bad in _edits(scene, task).items():
            rules.add(rule)
            assert _walk(grounded, tokenizer, bad) is None, rule
            assert _walk(grammar, tokenizer, bad) is not None, rule  # the plain grammar takes it
    assert {"a line the copied phrase does not describe", "a tallest that is not the tallest"} <= rules
    assert {"step 1 at the target's cell", "step 7 at the source's cell"} <= rules
    assert {"a rotation the skill does not turn to", "the gripper closed before the grasp"} <= rules


def test_a_phrase_that_names_nothing_in_the_scene_leaves_the_choice_free(grammar, tokenizer):
    scene, task = next((s, t) for s, t in episodes(12, seed=21) if t.kind == "place")
    answer = tokens.encode_answer(planner.plan(scene, task))
    source = next(line for line in _lines(answer) if line.startswith("Source"))
    phrase = source.split(":")[0].split(", ")[1]  # "Source, the red cube" or "Source, the left cube, by y, min"
    unknown = task.instruction.replace(phrase, "the gizmo", 1)
    assert unknown != task.instruction
    grounded = grammar.grounded([tokens.compact_line(o) for o in scene.objects], None, unknown)
    head = answer[: answer.index(source)] + "Source, the gizmo: "
    for obj in scene.objects:  # any graspable object may be the source, never a container
        reached = _walk(grounded, tokenizer, head + tokens.compact_line(obj) + "\n")
        assert (reached is None) == obj.is_container, obj.name


def test_evaluate_and_pending_value():
    assert evaluate("max(12 - 5, 1)") == 7
    assert evaluate(" top 25 + 7 + 1 ") == 33
    assert evaluate("min(3, (4 - 6))") == -2
    for text in ("Grasp Z", "", "3 +", "max(1", "7 * 2"):
        assert evaluate(text) is None
    assert pending_value("Safe Z = 7 + 25 + 3 = ") == "35"
    assert pending_value("Safe Z = 7 + 25 + 3 = 3") == "5"
    assert pending_value("Safe Z = 7 + 25 + 3 = 35") == ""
    assert pending_value("Safe Z = 7 + 25 + 3") is None
    assert pending_value("Grasp Z = ") is None


def test_reasoning_budget_forces_the_closing_tag(tokenizer):
    grammar = AnswerGrammar(tokenizer, reasoning_budget=3)
    state = grammar.advance(grammar.start, tokenizer.convert_tokens_to_ids("<think>"))
    for _ in range(3):
        state = grammar.advance(state, grammar.allowed(state)[0])
    assert grammar.allowed(state) == [tokenizer.convert_tokens_to_ids("</think>")]


def test_grounded_header_completes_past_the_budget_then_the_reasoning_closes(tokenizer):
    scene, task = episodes(1, seed=2)[0]
    answer = tokens.encode_answer(planner.plan(scene, task))
    lines = _lines(answer)
    safe_line = next(line for line in lines if line.startswith("Safe Z"))
    head = answer[: answer.index(safe_line)] + safe_line.rsplit(" = ", 1)[0] + " = "  # a value is due
    spent = _state_after(_grounded(AnswerGrammar(tokenizer), scene, task), tokenizer, head)[1][2]
    grounded = _grounded(AnswerGrammar(tokenizer, reasoning_budget=spent), scene, task)
    state = _state_after(grounded, tokenizer, head)
    close = tokenizer.convert_tokens_to_ids("</think>")
    value = safe_line.rsplit(" = ", 1)[1]
    assert close not in grounded.allowed(state)  # the header's heights are written whole
    assert all(value.startswith(text) for text in _texts(grounded, tokenizer, state))
    release = next(line for line in lines if line.startswith("Release Z"))
    state = _state_after(grounded, tokenizer, answer[: answer.index(release) + len(release) + 1])
    assert grounded.allowed(state) == [close]  # then the budget is spent
    state = grounded.advance(state, close)
    assert not grounded.is_final(state) and grounded.allowed(state)


def test_fast_decoder_logits_match_transformers(checkpoint):
    """Two rows of different lengths, each in its own cache columns, fed in two steps."""
    from transformers import AutoModelForCausalLM

    model = AutoModelForCausalLM.from_pretrained(checkpoint).eval()
    decoder = Qwen2Decoder(model)
    ids = torch.randint(0, model.config.vocab_size, (2, 17))
    decoder._rotary(64)
    caches = [
        (torch.zeros(2, decoder.kv_heads, 64, decoder.head_dim), torch.zeros(2, decoder.kv_heads, 64, decoder.head_dim))
        for _ in decoder.layers
    ]
    with torch.inference_mode():
        expected = [model(input_ids=ids[:1]).logits[0], model(input_ids=ids[1:, :9]).logits[0]]
        first = [ids[0, :12].tolist(), ids[1, :4].tolist()]
        got = decoder._forward_rows(first, [0, 0], caches, torch.tensor([11, 12 + 3]))
        assert torch.allclose(got[0], expected[0][11], atol=1e-4)
        assert torch.allclose(got[1], expected[1][3], atol=1e-4)
        then = [ids[0, 12:].tolist(), ids[1, 4:9].tolist()]  # 5 tokens each, every position's logits
        got = decoder._forward_rows(then, [12, 4], caches, torch.arange(10))
        assert torch.allclose(got[:5], expected[0][12:], atol=1e-4)
        assert torch.allclose(got[5:], expected[1][4:9], atol=1e-4)


@pytest.mark.parametrize(("constrained", "grounded"), [(True, True), (True, False), (False, False)])
def test_fast_decoder_and_generate_agree(checkpoint, constrained, grounded):
    options = {"constrained": constrained, "grounded": grounded, "max_new_tokens": 1000}
    fast = ModelPolicy(checkpoint, backend="fast", **options)
    slow = ModelPolicy(checkpoint, backend="generate", **options)
    batch = episodes(3, seed=5)  # prompts of different lengths: left padding in a batch
    assert fast.answer_batch(batch) == slow.answer_batch(batch)
    assert fast.answer_batch(batch[:1]) == slow.answer_batch(batch[:1])


@given(
    st.lists(st.integers(0, 4), max_size=40),
    st.lists(st.integers(0, 4), max_size=30),
    st.lists(st.integers(0, 4), min_size=1, max_size=20),
)
def test_incremental_drafts_equal_the_lookup(reference, prefix, grown):
    from alphaspace.decoding import draft_lookup
    from alphaspace.decoding.qwen2 import Drafts, first_ngrams

    drafts = Drafts(reference, first_ngrams(reference))
    drafts.extend(prefix)
    sequence = list(prefix)
    for token in grown:
        drafts.extend([token])
        sequence.append(token)
        assert drafts.lookup(4) == draft_lookup(sequence, 4, reference)


def test_speculation_keeps_the_greedy_output(checkpoint):
    from alphaspace.decoding import draft_lookup

    assert draft_lookup([1, 2, 3, 9, 1, 2, 3], 2) == [9, 1]
    assert draft_lookup([5, 6, 7], 3) == []
    policy = ModelPolicy(checkpoint, max_new_tokens=1000)
    batch = episodes(3, seed=13)
    policy.decoder.lookahead = 0
    plain = [policy.answer_batch([episode])[0] for episode in batch]
    forwards = policy.decoder.forwards
    policy.decoder.lookahead = 8
    speculated = [policy.answer_batch([episode])[0] for episode in batch]
    assert speculated == plain
    assert policy.decoder.accepted > 0
    assert policy.decoder.forwards - forwards < forwards


def test_constrained_answers_always_parse_and_unconstrained_ones_are_raw(checkpoint):
    batch = episodes(4, seed=11)
    policy = ModelPolicy(checkpoint, max_new_tokens=1000)
    plans = policy.plan_batch(batch)  # an untrained model, yet every answer parses: a plan or a refusal
    assert all(len(plan.actions) == 7 if isinstance(plan, Plan) else plan.reason in REFUSAL_REASONS for plan in plans)
    assert policy.plan(*batch[0]) == plans[0]
    # Unconstrained, with a budget a whole answer fits in: the untrained model's raw text, which the
    # grammar would not have let through.
    raw = ModelPolicy(checkpoint, constrained=False, max_new_tokens=1000)
    for answer in raw.answer_batch(batch):
        with pytest.raises(ParseError):
            tokens.parse_answer(answer)
    with pytest.raises(ParseError):
        raw.plan_batch(batch)


def test_grounded_answers_of_an_untrained_model_quote_the_scene(checkpoint):
    policy = ModelPolicy(checkpoint, max_new_tokens=1000)
    batch = episodes(6, seed=17)
    for (scene, task), answer in zip(batch, policy.answer_batch(batch), strict=True):
        lines: dict[str, str] = {}
        for line in _lines(answer):
            role = re.fullmatch(r"(Tallest|Source|Target)(?:, ([^:]*))?: ([<\[].*)", line)
            if role is not None:
                lines.setdefault(role[1], role[3])
                assert role[2] is None or role[2] in name_phrases(task.instruction)  # a phrase it was given
        scene_lines = {tokens.compact_line(obj) for obj in scene.objects}
        reply = tokens.parse_reply(answer)
        if isinstance(reply, Refusal):  # the grammar lets the model refuse, with the scene's own candidates
            assert set(reply.candidates) <= set(scene.objects) and lines["Tallest"] in scene_lines
            continue
        point = tokens.named_point_line(task.instruction)
        source, target, tallest = lines["Source"], lines["Target"], lines["Tallest"]
        assert source in scene_lines and tallest in scene_lines
        assert target in scene_lines | {point} and target != source
        steps = [tokens.encode_step(action).split('"') for action in tokens.parse_answer(answer).actions]
        cited = {re.search(r"<\|\d+-\d+\|><\|local-\d-\d\|>", line)[0] for line in (source, target)}
        assert {step[1] + step[3] for step in steps} <= cited


def _state_after(grammar, tokenizer, text):
    state = grammar.start
    for token_id in tokenizer(text, add_special_tokens=False)["input_ids"]:
        state = grammar.advance(state, token_id)
    return state


def _texts(grammar, tokenizer, state):
    return {tokenizer.decode([t]) for t in grammar.allowed(state)}


def test_grounded_sums_are_forced_and_steps_take_only_the_computed_values(grammar, tokenizer):
    for scene, task in episodes(6, seed=4):
        grounded = _grounded(grammar, scene, task)
        answer = tokens.encode_answer(planner.plan(scene, task))
        lines = _lines(answer)
        safe_line = next(line for line in lines if line.startswith("Safe Z"))
        before_value, value = safe_line.rsplit(" = ", 1)
        head = answer[: answer.index(safe_line)] + before_value + " = "
        # After "... = " only the sum's own digits may come; the plain grammar takes any reasoning token.
        forced = _texts(grounded, tokenizer, _state_after(grounded, tokenizer, head))
        assert forced and all(text and value.startswith(text) for text in forced)
        assert len(_texts(grammar, tokenizer, _state_after(grammar, tokenizer, head))) > 100
        # Each step's Z: only the height line its place in the plan names (the plan schema's).
        computed = {line.split(" Z = ")[0].lower(): line.rsplit(" = ", 1)[1] for line in lines if " Z = " in line}
        for k, height in enumerate((spec.z for spec in PICK_AND_PLACE.steps), start=1):
            step = next(line for line in lines if line.startswith(f"Step {k}: "))
            step_head = answer[: answer.index(step)] + step[: step.index('", ', step.index("<|local")) + 3]
            firsts = _texts(grounded, tokenizer, _state_after(grounded, tokenizer, step_head))
            assert firsts and all(computed[height].startswith(text) for text in firsts), (k, firsts)
            assert len(_texts(grammar, tokenizer, _state_after(grammar, tokenizer, step_head))) > len(firsts)


def test_prefilled_think_tag_is_part_of_the_answer(checkpoint, tmp_path):
    policy = ModelPolicy(checkpoint, max_new_tokens=1000)
    template = policy.tokenizer.chat_template.replace(
        "<|assistant|>{%- endif -%}", "<|assistant|>{{ '<think>\\n' }}{%- endif -%}"
    )
    assert template != policy.tokenizer.chat_template
    policy.tokenizer.chat_template = template
    assert chat_prefill(policy.tokenizer) == "<think>\n"
    grammar = AnswerGrammar(policy.tokenizer, prefill="<think>\n")
    assert grammar.start != AnswerGrammar(policy.tokenizer).start


def test_bad_checkpoints_are_refused(tmp_path):
    with pytest.raises(CheckpointError, match=r"no config\.json"):
        ModelPolicy(tmp_path)
    bare = tiny_checkpoint(tmp_path / "bare", with_semantic_tokens=False)
    with pytest.raises(CheckpointError, match="semantic tokens"):
        ModelPolicy(bare)
    desk = tiny_checkpoint(tmp_path / "desk", encoding="desk")
    with pytest.raises(CheckpointError, match="'desk' encoding"):
        ModelPolicy(desk, encoding="compact")


def _relative(count, seed):
    return [(s, t) for s, t in episodes(count, seed=seed, references=1.0) if t.source_ref or t.target_ref]


def _resolution_edits(scene, task):
    """Answers whose resolution of a reference contradicts the quoted values, by the contradiction."""
    answer = tokens.encode_answer(planner.plan(scene, task))
    lines = _lines(answer)
    block = next(k for k, line in enumerate(lines) if " by " in line and line.endswith(":"))
    role = lines[block].split(",")[0]
    chosen_at = next(k for k in range(block, len(lines)) if lines[k].startswith(f"{role}: "))
    candidates = lines[block + 1 : chosen_at - 1]
    chosen = lines[chosen_at].removeprefix(f"{role}: ")
    other = next(c.rsplit(" ", 2)[0] for c in candidates if c.rsplit(" ", 2)[0] != chosen)
    first = candidates[0].rsplit(" ", 1)
    best = lines[chosen_at - 1].split(" ")
    flipped = "max" if best[0] == "min" else "min"
    measure = lines[block].split(", by ")[1].split(",")[0]
    edits = {
        "a measure the phrase does not say": answer.replace(
            lines[block], lines[block].replace(f", by {measure},", ", by height," if measure != "height" else ", by x,")
        ),
        "another candidate chosen": "\n".join([*lines[:chosen_at], f"{role}: {other}", *lines[chosen_at + 1 :]]),
        "a candidate's value not its own": answer.replace(candidates[0], f"{first[0]} {int(first[1]) + 1}", 1),
        "a best value that is not the best": answer.replace(lines[chosen_at - 1], f"{best[0]} {int(best[1]) + 1}", 1),
        "the other direction's value": answer.replace(lines[chosen_at - 1], f"{flipped} {best[1]}", 1),
    }
    if len(candidates) >= 3:  # every candidate the phrase names is compared
        left_out = next(c for c in candidates if c.rsplit(" ", 2)[0] != chosen)
        edits["a candidate left out"] = "\n".join(line for line in lines if line != left_out)
    return edits


def test_grounded_grammar_makes_a_relative_choice_follow_from_the_quoted_values(grammar, tokenizer):
    checked, rules = 0, set()
    for scene, task in _relative(16, seed=8):
        grounded = _grounded(grammar, scene, task)
        answer = tokens.encode_answer(planner.plan(scene, task))
        assert grounded.is_final(_walk(grounded, tokenizer, answer))
        for rule, bad in _resolution_edits(scene, task).items():
            rules.add(rule)
            assert _walk(grounded, tokenizer, bad) is None, rule
            assert _walk(grammar, tokenizer, bad) is not None, rule  # the plain grammar takes it
        # Once "min 13" (or "max ...") is written, only the best candidate's line may follow.
        lines = _lines(answer)
        best_at = next(k for k, line in enumerate(lines) if line.split(" ")[0] in ("min", "max"))
        start = len("\n".join(lines[: best_at + 1]) + "\n")
        end = start + len(lines[best_at + 1]) + 1
        state, written = grounded.start, ""
        for token_id in tokenizer(answer, add_special_tokens=False)["input_ids"]:
            if start <= len(written) < end:
                rest = answer[len(written) : end]
                allowed = _texts(grounded, tokenizer, state)
                assert all(rest.startswith(text) or text.startswith(rest) for text in allowed), rest
            state = grounded.advance(state, token_id)
            written += tokenizer.decode([token_id])
        checked += 1
    assert checked >= 8 and "a candidate left out" in rules and "a measure the phrase does not say" in rules


def test_a_moves_target_is_its_point_not_the_sources_phrase_again(grammar, tokenizer):
    checked = 0
    for scene, task in _relative(40, seed=5) + episodes(12, seed=5):
        if task.kind != "move":
            continue
        grounded = _grounded(grammar, scene, task)
        lines = _lines(tokens.encode_answer(planner.plan(scene, task)))
        source = next(line for line in lines if line.startswith("Source,"))  # "Source, <phrase>..."
        at = next(k for k, line in enumerate(lines) if line.startswith("Target: ["))
        head = "\n".join(lines[:at]) + "\n"
        assert _walk(grounded, tokenizer, head + lines[at] + "\n") is not None
        again = head + "Target" + source[len("Source") :].split(":")[0]  # the source's phrase copied
        assert _walk(grounded, tokenizer, again) is None, again
        assert _walk(grammar, tokenizer, again) is not None  # the plain grammar takes it
        checked += 1
    assert checked >= 5


def test_name_phrases_are_the_instructions_own():
    text = "Could you put the triangular prism nearest to the magenta triangular prism on the left cube, please?"
    phrases = name_phrases(text)
    assert "the triangular prism nearest to the magenta triangular prism" in phrases
    assert "the left cube" in phrases and "the left cube, please" not in phrases
    assert "the magenta triangular prism" not in phrases  # the anchor, inside the first phrase
    assert "the triangular prism" not in phrases  # whole phrases only: a copy cannot stop half-way
    assert all(text.count(p) for p in phrases) and name_phrases("Grab it") == []


def test_a_budget_too_small_for_the_steps_is_refused_when_decoding_is_constrained(checkpoint):
    with pytest.raises(ValueError, match=r"max_new_tokens must exceed the \d+ tokens 7 steps may need"):
        ModelPolicy(checkpoint, max_new_tokens=50)
    assert ModelPolicy(checkpoint, constrained=False, max_new_tokens=50).grammar_for(None, "x") is None


def test_tokens_no_encoding_yields_are_never_allowed(tokenizer):
    """A byte-level token spelt outside the byte alphabet (the offline vocabulary's bare " " beside
    "Ġ") decodes to text that no encoding gives and that llguidance reads as no text: no grammar
    takes it, so a served model under vLLM and our decoder choose among the same tokens."""
    from alphaspace.decoding.grammar import unspelt_ids

    unspelt = unspelt_ids(tokenizer)
    bare = [t for t in range(len(tokenizer)) if tokenizer.convert_ids_to_tokens(t) == " "]
    assert bare and set(bare) <= unspelt
    assert not unspelt & set(tokenizer.added_tokens_decoder)
    text = "".join(tokens.compact_line(o) for o in episodes(3, seed=2)[0][0].objects) + " Release Z = 3 + 1"
    assert not unspelt & set(tokenizer(text, add_special_tokens=False)["input_ids"])  # never an encoding's
    grammar = AnswerGrammar(tokenizer, reasoning_budget=50)
    assert all(grammar.token_symbols[t] is None for t in unspelt)
    state = grammar.advance(grammar.start, tokenizer.convert_tokens_to_ids("<think>"))
    assert not unspelt & set(grammar.allowed(state))
