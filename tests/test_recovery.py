"""Recovery conversations (``alphaspace.recovery``): the closed loop's follow-up turn, the rows a
dataset holds of it, their checks, and the loss mask over every assistant turn."""

import random
import re

import pytest

from alphaspace import tokens
from alphaspace.dataset import GenerateConfig, kind_schedule, make_sample
from alphaspace.evaluation.closed_loop import FEEDBACK_OPENING, run_closed_loop
from alphaspace.evaluation.suites import load_suite
from alphaspace.lines import compact_line, compact_order
from alphaspace.planner import plan
from alphaspace.recovery import recovery_turns
from alphaspace.tasks import sample_episode
from alphaspace.tasks.kinds import get_kind
from alphaspace.train.tokenizer import END_TOKEN, build_offline_tokenizer
from alphaspace.validate import check_row
from alphaspace.world import get_profile

MIX = {"place": 1, "stack": 1, "move": 1, "sort": 1}


def _rows(fraction: float, count: int = 80) -> list[dict]:
    config = GenerateConfig(samples=count, mix=MIX, encoding="compact", seed=4, recovery_fraction=fraction)
    return [make_sample(config, index, kind) for index, kind in enumerate(kind_schedule(config))]


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    return _rows(0.5)


def test_a_recovery_is_the_plan_the_feedback_and_observation_after_it_and_the_plan_from_there():
    """The first exchange is the episode's prompt and the oracle's plan; the follow-up is EB's
    feedback after that plan ran under a disturbance, then the prompt of the scene as observed
    (an object nudged or dropped elsewhere shows where it is now); the answer plans from there."""
    rng = random.Random(1)
    moved = held = 0
    for number in range(24):
        scene, task = sample_episode(rng, ("place", "stack", "move", "sort")[number % 4], get_profile("default"))
        turns = recovery_turns(scene, task, seed=100 + number, encoding="compact")
        if turns is None:
            continue
        assert [m["role"] for m in turns] == ["user", "assistant", "user", "assistant"]
        assert turns[0]["content"] == tokens.encode_prompt(scene, task.instruction, "compact")
        feedback, _, prompt = turns[2]["content"].partition("\n\n")
        assert feedback.startswith(FEEDBACK_OPENING) and "The current reward obtained is 0.0." in feedback
        observed, instruction = tokens.decode_compact(prompt)
        assert instruction == task.instruction
        assert sorted(o.key for o in observed.objects) == sorted(o.key for o in scene.objects)
        moved += sorted(observed.objects, key=repr) != sorted(scene.objects, key=repr)
        replan = tokens.parse_reply(turns[3]["content"])
        schema = get_kind(task.kind).schema
        if observed.held is not None:  # the carry found no path: the plan goes on from the grasp
            assert len(replan.actions) == schema.count - schema.grasp_steps
            held += 1
        else:
            assert len(replan.actions) == schema.count
    assert moved >= 3 and held >= 3


def test_recovery_rows_come_at_their_rate_and_leave_every_other_row_as_it_was(rows):
    plain = _rows(0.0)
    recoveries = [k for k, row in enumerate(rows) if len(row["Conversation"]) == 4]
    assert 15 <= len(recoveries) <= 45  # half drawn, most of them disturbed enough to need a replan
    for k, (row, before) in enumerate(zip(rows, plain, strict=True)):
        if k in recoveries:
            assert row["Conversation"][:2] == before["Conversation"] and row["solution"] == before["solution"]
        else:
            assert row == before


def test_validate_checks_a_recoverys_second_exchange(rows):
    row = next(row for row in rows if len(row["Conversation"]) == 4 and not row["refusal"])
    assert check_row(row) == []
    follow, replan = row["Conversation"][2], row["Conversation"][3]
    no_feedback = row | {
        "Conversation": [
            *row["Conversation"][:2],
            {**follow, "content": follow["content"].partition("\n\n")[2]},
            replan,
        ]
    }
    assert [kind for kind, _ in check_row(no_feedback)] == ["recovery-feedback"]
    short = replan["content"].rsplit("\nStep ", 1)[0]
    cut = row | {"Conversation": [*row["Conversation"][:3], {**replan, "content": short}]}
    assert [kind for kind, _ in check_row(cut)] == ["recovery-parse"]  # six steps: no kind plans so
    three = row | {"Conversation": row["Conversation"][:3]}
    assert [kind for kind, _ in check_row(three)] == ["malformed-row"]


def test_validate_checks_a_continuation_from_the_gripper_as_the_whole_plan_it_completes(rows):
    going_on = [
        row for row in rows if len(row["Conversation"]) == 4 and tokens.HELD_TOKEN in row["Conversation"][2]["content"]
    ]
    assert len(going_on) >= 3
    for row in going_on:
        assert check_row(row) == []
    row = going_on[0]
    replan = row["Conversation"][3]["content"]
    lower = re.sub(r"(Step 1: \[[^\]]*?, )(\d+)(, 0, 60)", lambda m: f"{m[1]}{int(m[2]) - 5}{m[3]}", replan, count=1)
    assert lower != replan
    low = row | {"Conversation": [*row["Conversation"][:3], {"role": "assistant", "content": lower}]}
    assert check_row(low)  # the lift from the gripper goes lower than the safe height
    whole = row | {"Conversation": [*row["Conversation"][:3], row["Conversation"][1]]}
    assert check_row(whole)  # the whole plan again: its first step would open the fingers


def test_the_loss_covers_every_assistant_turn_and_no_prompt_or_feedback(rows):
    """The chat template marks both answers of a recovery (each with its end token) for the loss,
    as SFT's assistant-only loss reads them, and nothing of the prompts or of the feedback."""
    conversation = next(row["Conversation"] for row in rows if len(row["Conversation"]) == 4)
    texts = [m["content"] for row in rows for m in row["Conversation"]]
    tokenizer = build_offline_tokenizer(texts, vocab_size=400)
    encoded = tokenizer.apply_chat_template(
        conversation, tokenize=True, return_dict=True, return_assistant_tokens_mask=True
    )
    ids, mask = encoded["input_ids"], encoded["assistant_masks"]
    spans, current = [], []
    for token, flag in zip(ids, mask, strict=True):
        if flag:
            current.append(token)
        elif current:
            spans.append(current)
            current = []
    if current:
        spans.append(current)
    answers = [m["content"] for m in conversation if m["role"] == "assistant"]
    assert [tokenizer.decode(span) for span in spans] == [answer + END_TOKEN for answer in answers]
    unmarked = tokenizer.decode([token for token, flag in zip(ids, mask, strict=True) if not flag])
    assert conversation[2]["content"].partition("\n\n")[0] in unmarked  # the feedback: never trained on


class _Listening:
    """A policy that keeps a conversation: it answers the oracle's plan for the scene its last turn
    observed (a first turn: the episode's), and keeps what it was asked."""

    encoding = "compact"

    def __init__(self):
        self.asked = []

    def answer_batch(self, episodes):
        return [tokens.encode_answer(plan(scene, task)) for scene, task in episodes]

    def answer_conversations(self, conversations):
        self.asked += [messages for messages, _, _ in conversations]
        return [tokens.encode_answer(plan(scene, task)) for _, scene, task in conversations]


def test_the_closed_loop_asks_a_later_turn_with_the_last_exchange_and_the_feedback():
    """As the recovery samples train it: the prompt of the view the last plan was made from, that
    plan, then EB's feedback and the prompt of the scene observed after it ran; with chat off the
    policy is asked from the observed scene alone."""
    suite = load_suite("disturbed-300", limit=30)
    listening = _Listening()
    run = run_closed_loop(suite.episodes, listening, "kinematic", [suite.disturbance(k) for k in range(30)])
    replanned = [r for r in run.records if r["replans"]]
    assert replanned and len(listening.asked) == sum(r["replans"] for r in replanned)
    for messages in listening.asked:
        assert [m["role"] for m in messages] == ["user", "assistant", "user"]
        feedback, _, prompt = messages[2]["content"].partition("\n\n")
        assert feedback.startswith(FEEDBACK_OPENING) and tokens.decode_compact(prompt)
    first = replanned[0]
    assert listening.asked[0][1]["content"] == first["turns"][0]["answer"]
    assert listening.asked[0][2]["content"].startswith(first["turns"][0]["feedback"])
    single = _Listening()
    run_closed_loop(suite.episodes, single, "kinematic", [suite.disturbance(k) for k in range(30)], chat=False)
    assert single.asked == []


def test_a_model_answers_a_conversation_under_its_last_scenes_grammar(tmp_path):
    """``ModelPolicy.answer_conversations``: a random tiny model, constrained, answers a recovery
    conversation's follow-up with a plan that parses, grounded in the observed scene."""
    from alphaspace.policies import ModelPolicy
    from train_helpers import tiny_checkpoint

    policy = ModelPolicy(tiny_checkpoint(tmp_path / "model"), max_new_tokens=1000)
    rng = random.Random(2)
    scene, task = sample_episode(rng, "place", get_profile("default"))
    turns = next(
        t for seed in range(50) if (t := recovery_turns(scene, task, seed=seed, encoding="compact")) is not None
    )
    observed, _ = tokens.decode_compact(turns[2]["content"].partition("\n\n")[2])
    (answer,) = policy.answer_conversations([(turns[:3], observed, task)])
    tokens.parse_reply(answer)  # a plan or a refusal, whole
    tallest = observed.objects[compact_order(observed)[0]]
    assert f"Tallest: {compact_line(tallest)}" in answer  # the grammar is the observed scene's
