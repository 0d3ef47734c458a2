"""The closed loop (``evaluation.closed_loop``), the oracle's replanning (``OraclePolicy.replan``),
the disturbances (``judging.disturbances``) and the disturbed suite; the kinematic judge, but for
one physics episode and the env."""

import dataclasses
import json

import numpy as np
import pytest

from alphaspace import tokens
from alphaspace.cli import main
from alphaspace.evaluation.closed_loop import (
    DONE,
    NO_PROGRESS,
    STEP_LIMIT,
    SUCCESS,
    LoopEpisode,
    ask,
    closed_loop_episode,
    feedback_text,
    random_action,
    run_closed_loop,
)
from alphaspace.evaluation.runner import evaluate, markdown_table
from alphaspace.evaluation.suites import SUITE_DISTURBANCES, load_suite
from alphaspace.judging import KinematicEpisode
from alphaspace.judging.disturbances import (
    MOVING_TARGET,
    NO_PATH,
    NO_PATH_MESSAGE,
    NOISE,
    NUDGE,
    SLIP,
    DisturbanceError,
    Disturbances,
    DisturbedEpisode,
    Draws,
)
from alphaspace.judging.outcome import MAX_STEPS, Observation, StepFeedback
from alphaspace.planner import plan
from alphaspace.policies import OraclePolicy
from alphaspace.tasks import Episode, Task
from alphaspace.tasks.kinds import get_kind
from alphaspace.tasks.references import Reference
from alphaspace.tasks.schema import PICK_AND_PLACE, PlanSchema, StepSpec
from alphaspace.tasks.sort import SORT_SCHEMA
from alphaspace.world import CLOSED, OPEN, Action, Plan, Scene, SceneObject
from test_sim import PLACE, SCENE  # the simulator tests' scene: a cube, a container, two others

STANDARD = load_suite("standard-900").episodes
EPISODES = load_suite("standard-900", limit=9).episodes  # three each of place, stack and move
ORACLE = OraclePolicy()
SORTS = load_suite("sort-300", limit=4).episodes
WIPES = load_suite("wipe-300", limit=4).episodes


def test_feedback_is_eb_manipulations_text():
    valid = StepFeedback(7, (1,) * 7, "reached", "Reached [30, 72, 8].")
    assert feedback_text("Put the Red cube into the box", 7, valid, 1.0) == (
        "You are currently performing the task intended to put the red cube into the box. At this moment, "
        "you have completed executing 7 steps. Last action is valid. The current reward obtained is 1.0."
    )
    dropped = StepFeedback(5, (1,) * 7, "dropped", "Reached [30, 72, 30]. Dropped the red cube.")
    assert feedback_text("Stack it.", 5, dropped, 0.0).endswith(
        "executing 5 steps. Last action is invalid. Dropped the red cube. The current reward obtained is 0.0."
    )


@pytest.mark.parametrize("index", range(len(EPISODES)))
def test_an_undisturbed_oracle_episode_is_one_plan_as_in_the_open_loop(index):
    scene, task = EPISODES[index]
    record = closed_loop_episode(scene, task, ORACLE)
    assert record["success"] and record["ended"] == SUCCESS
    assert (record["replans"], record["steps"], len(record["turns"])) == (0, 7, 1)
    assert record["plan"] == plan(scene, task).to_lists()
    assert "Last action is valid. The current reward obtained is 1.0." in record["turns"][0]["feedback"]


def test_the_oracle_continues_from_the_gripper_by_its_schema():
    assert PICK_AND_PLACE.grasp_steps == SORT_SCHEMA.grasp_steps == 3
    # Grasp, let go and grasp again: the plan goes on after the second closing, whatever the count.
    regrasp = PlanSchema(
        "regrasp",
        (
            StepSpec("source", "safe", OPEN),
            StepSpec("source", "grasp", CLOSED),
            StepSpec("source", "grasp", OPEN),
            StepSpec("source", "grasp", CLOSED),
            StepSpec("source", "safe", CLOSED),
            StepSpec("target", "release", OPEN),
        ),
        ("grasp", "safe", "release"),
    )
    assert regrasp.grasp_steps == 4 and regrasp.from_grasp().steps == regrasp.steps[4:]
    for scene, task in EPISODES:
        whole = plan(scene, task)
        episode = KinematicEpisode(scene, task)
        for action in whole.actions[:4]:  # approach, lower, close, lift
            episode.step(action)
        observation = episode.observe()
        assert observation.held == observation.scene.held == task.source
        rest = ORACLE.replan(observation, task)
        assert rest.actions == whole.actions[3:]  # lift (again, in place), carry, lower, release
        for action in rest.actions:
            episode.step(action)
        episode.finish()
        assert episode.outcome().success
        done = ORACLE.replan(episode.observe(), task)  # achieved: the oracle answers done
        assert isinstance(done, Plan) and done.actions == () and done.reasoning.startswith("Done:")


def test_between_plans_the_kinematic_hand_withdraws_as_the_physics_one_does():
    """So that the next plan's first move starts clear: released low over a point, the hand would
    otherwise sweep across the table to the next approach."""
    task = Task("move", 0, target_cell=(55, 40), instruction="Move the red cube to [55, 40]")
    episode = KinematicEpisode(SCENE, task)
    for action in plan(SCENE, task).actions:
        episode.step(action)
    episode.finish()
    low = episode.world.tip[2]
    assert episode.outcome().success
    episode.withdraw()
    assert episode.world.tip[2] == low + 20 and episode.outcome().success


def test_the_oracle_replans_by_identity_when_a_reference_no_longer_holds():
    red, blue = SceneObject("red", "cube", 30, 20, 6), SceneObject("blue", "cube", 30, 60, 6)
    scene = Scene((red, blue, SceneObject("green", "container", 75, 50, 6)))
    left = Reference("left", "cube")
    task = Task("place", 0, 2, instruction="Put the left cube into the container", source_ref=left)
    task.check(scene)
    swapped = Scene((SceneObject("red", "cube", 30, 80, 6), *scene.objects[1:]))  # the red cube moved right
    again = ORACLE.replan(Observation(swapped, ()), task)
    assert (again.actions[0].x, again.actions[0].y) == (30, 80)


@pytest.mark.parametrize("kind", ["slip", "nudge"])
def test_the_closed_loop_recovers_what_the_open_loop_loses(kind):
    disturbances = Disturbances(**{kind: 1.0})
    episodes = [Episode(scene, task, seed=k) for k, (scene, task) in enumerate(EPISODES)]
    closed = run_closed_loop(episodes, ORACLE, disturbances=disturbances).records
    suite = load_suite("standard-900", limit=9)
    opened = evaluate(suite, ORACLE, "kinematic", workers=1, progress=False, disturbances=disturbances)
    assert all(r["disturbances"] == [kind] for r in closed)
    assert sum(r["success"] for r in closed) == len(closed)
    assert all(r["replans"] >= 1 and r["steps"] <= MAX_STEPS for r in closed)
    assert sum(r["success"] for r in opened.episodes) <= len(closed) // 2
    if kind == "slip":  # found dropped at the carry, the loop stops there and plans again
        assert all(r["statuses"][4] == "dropped" and r["steps"] == 12 for r in closed)


def test_a_moving_target_is_followed():
    disturbances = Disturbances(moving_target=1.0)
    targets = [Episode(s, t, seed=k) for k, (s, t) in enumerate(EPISODES) if t.target is not None]
    records = run_closed_loop(targets, ORACLE, disturbances=disturbances).records
    assert all(r["success"] for r in records)
    moved = [r for r in records if "moved" in r["disturbance_notes"][0]]
    assert len(moved) >= len(records) - 1 and all(r["replans"] == 1 and r["steps"] == 14 for r in moved)


def test_observation_noise_changes_what_the_policy_sees_not_the_judge():
    scene, task = EPISODES[0]
    draws = Disturbances(noise=1.0).draw(5)
    episode = DisturbedEpisode(KinematicEpisode(scene, task), scene, task, draws)
    seen = episode.observe().scene
    assert seen != scene and all(
        abs(a.x - b.x) <= 1 and abs(a.y - b.y) <= 1 for a, b in zip(seen.objects, scene.objects, strict=True)
    )
    assert episode.episode.observe().scene == scene  # the judge's own state
    assert draws.first_view(scene) != scene and draws.first_view(scene) == draws.first_view(scene)


def _run_open(episodes, disturbances):
    """Each episode's oracle plan (from the scene it is shown) run whole through its disturbances:
    (the disturbed episode, what the policy was shown first, the outcome)."""
    runs = []
    for episode in episodes:
        scene, task = episode
        draws = disturbances.draw(episode.seed)
        judged = DisturbedEpisode(KinematicEpisode(scene, task), scene, task, draws)
        view = draws.first_view(scene)
        for action in plan(view, task).actions:
            judged.step(action)
        judged.finish()
        runs.append((judged, view, judged.outcome()))
    return runs


SPREAD = load_suite("standard-900", limit=500).episodes  # 500 spread over place, stack and move


@pytest.mark.parametrize(
    ("name", "rate"), [(SLIP, 0.3), (NUDGE, 0.2), (MOVING_TARGET, 0.25), (NO_PATH, 0.2), (NOISE, 0.15)]
)
def test_each_disturbance_fires_at_its_rate_and_is_reproducible(name, rate):
    """Over 500 seeded episodes, open loop, each disturbance alone acts in its share of them: a slip
    is a dropped step, a nudge moves the source, a moving target moves the target or finds no room
    for it (a task with a target object only: place and stack), noise changes the scene shown."""
    disturbances = Disturbances.from_dict({name: rate})
    runs = _run_open(SPREAD, disturbances)
    eligible = [run for run, e in zip(runs, SPREAD, strict=True) if name != MOVING_TARGET or e.task.target is not None]
    if name == NOISE:
        acted = [view != episode.scene for (_, view, _), episode in zip(runs, SPREAD, strict=True)]
    else:
        acted = [bool(judged.events) for judged, _, _ in eligible]
    assert abs(sum(acted) / len(eligible) - rate) <= 0.05, sum(acted) / len(eligible)
    for (judged, _, outcome), episode in zip(runs, SPREAD, strict=True):
        drawn = name in judged.draws.fires
        if name == SLIP:
            assert ("dropped" in outcome.statuses()) == drawn == (SLIP in judged.fired)
        if name == NUDGE:  # the source has moved once the first step has run
            scene, task = episode
            fresh = DisturbedEpisode(KinematicEpisode(scene, task), scene, task, judged.draws)
            fresh.step(plan(scene, task).actions[0])
            moved = fresh.episode.observe().scene.objects[task.source] != scene.objects[task.source]
            assert moved == drawn == (NUDGE in judged.fired)
        if name == NO_PATH:  # the carry is refused: one unreachable step, the first carry
            refused = [step for step in outcome.steps if step.message == NO_PATH_MESSAGE]
            assert len(refused) == drawn == (NO_PATH in judged.fired)
            assert all(step.status == "unreachable" for step in refused)
        if name == MOVING_TARGET and drawn and episode.task.kind == "stack":
            assert MOVING_TARGET in judged.fired  # room for an object, if not always for a container
    # The same seeds draw the same again; another salt draws others.
    again = _run_open(SPREAD[:40], disturbances)
    assert [(o.to_dict(), o.notes, v) for _, v, o in again] == [(o.to_dict(), o.notes, v) for _, v, o in runs[:40]]
    salted = dataclasses.replace(disturbances, salt=1)
    assert [salted.draw(e.seed).fires for e in SPREAD] != [disturbances.draw(e.seed).fires for e in SPREAD]


@pytest.mark.parametrize("judge", ["kinematic", "physics"])
def test_no_path_leaves_the_source_held_and_the_oracle_goes_on_from_the_grasp(judge):
    """The observation after a carry with no path marks the source held, the prompt says so, and the
    replan is the kind's steps after the grasp, which finish the task."""
    for episode in SORTS[:2] + WIPES[:2] + STANDARD[:2]:
        record = closed_loop_episode(
            episode.scene, episode.task, ORACLE, judge, Disturbances(no_path=1.0), seed=episode.seed
        )
        assert record["success"] and record["replans"] == 1, record["reason"]
        first, second = record["turns"]
        assert "Last action is invalid. Could not find a path." in first["feedback"]
        schema = get_kind(episode.task.kind).schema
        assert len(second["plan"]) == schema.count - schema.grasp_steps
        assert second["plan"] == first["plan"][schema.grasp_steps :] or judge == "physics"
    loop = LoopEpisode.start(STANDARD[0], "kinematic", Disturbances(no_path=1.0))
    loop.take(ask(ORACLE, [loop])[0])
    held = loop.view.scene
    assert held.held == STANDARD[0].task.source
    prompt = tokens.encode_prompt(held, STANDARD[0].task.instruction, "compact")
    assert f"{tokens.compact_line(held.objects[held.held])}\n{tokens.HELD_TOKEN}" in prompt
    assert tokens.decode_compact(prompt)[0].held is not None


def test_a_higher_rate_only_adds_episodes():
    low, high = Disturbances(slip=0.2), Disturbances(slip=0.4)
    for episode in STANDARD[:200]:
        assert SLIP not in low.draw(episode.seed).fires or SLIP in high.draw(episode.seed).fires


def test_rates_are_checked():
    with pytest.raises(DisturbanceError, match="slip rate must be a number in"):
        Disturbances(slip=1.5)
    with pytest.raises(DisturbanceError, match="unknown disturbances"):
        Disturbances.from_dict({"wobble": 0.1})
    assert Disturbances.from_dict({"moving-target": 0.5}).moving_target == 0.5


class _Scripted:
    """A text policy that gives its answers in turn, over and over."""

    name = "scripted"

    def __init__(self, *answers):
        self.answers, self.asked = [a if isinstance(a, str) else tokens.encode_answer(a) for a in answers], 0

    def answer_batch(self, episodes):
        answer = self.answers[self.asked % len(self.answers)]
        self.asked += 1
        return [answer for _ in episodes]


def _hover(*cells):
    """Seven steps that move the open hand between ``cells`` (x, y, z) and grasp nothing."""
    return Plan(tuple(Action(*cells[k % len(cells)], 0, 60, 90, OPEN) for k in range(7)))


def test_a_malformed_answer_mid_episode_runs_one_random_action_and_goes_on():
    """EB's rule: a format error on that turn and one random action; the loop asks again."""
    whole = plan(SCENE, PLACE)
    late = Plan(whole.actions[:4] + (Action(10, 50, 60, 0, 60, 90, CLOSED),) * 3)  # grasps, lifts, keeps it
    policy = _Scripted(late, "Step 1: nonsense", Plan(whole.actions[3:]))
    record = closed_loop_episode(SCENE, PLACE, policy, seed=11)
    first, second, third = record["turns"][:3]
    assert first["steps"] == 7 and second["error_kind"] == "format" and second["steps"] == 1
    assert second["random_action"] == random_action(11, 2).to_list()
    assert record["format_errors"] == 1 and third["error_kind"] is None and third["steps"] >= 1
    assert record["error_kind"] is None and record["ended"] != "lost"  # the episode went on


def test_the_loop_ends_on_done_on_no_progress_and_at_the_step_limit():
    done = closed_loop_episode(SCENE, PLACE, _Scripted(_hover((50, 50, 40)), "<think>\nDone.\n</think>"))
    assert (done["ended"], done["steps"], done["success"]) == (DONE, 7, False)
    refused = closed_loop_episode(SCENE, PLACE, _Scripted("Refuse: absent"))
    assert refused["ended"] == DONE and refused["outcome"] == "refused" and refused["steps"] == 0
    # Around the cube and up again, grasping nothing: the same plan, the same scene, the same
    # feedback twice, and the third time it is not run.
    stuck = closed_loop_episode(SCENE, PLACE, _Scripted(_hover((30, 30, 30), (30, 30, 1))))
    assert (stuck["ended"], stuck["steps"], len(stuck["turns"])) == (NO_PROGRESS, 14, 3)
    wander = _Scripted(_hover((50, 50, 40), (60, 50, 40)), _hover((50, 60, 40)))  # not the same plan twice
    limit = closed_loop_episode(SCENE, PLACE, wander)
    assert (limit["ended"], limit["steps"], [t["steps"] for t in limit["turns"]]) == (STEP_LIMIT, 15, [7, 7, 1])


def test_the_disturbed_suite_carries_its_rates_and_the_report_its_replans(tmp_path, capsys):
    suite = load_suite("disturbed-300")
    assert len(suite.episodes) == 300 and set(suite.disturbances) == {SUITE_DISTURBANCES["disturbed-300"]}
    assert suite.disturbance(0) == Disturbances(slip=0.3, nudge=0.2)
    assert load_suite("standard-900", limit=3).disturbances == []  # older lines have none
    small = load_suite("disturbed-300", limit=30)
    assert len(small.disturbances) == 30
    closed = evaluate(small, ORACLE, "kinematic", progress=False, closed_loop=True)
    opened = evaluate(small, ORACLE, "kinematic", workers=1, progress=False)
    summary = closed.summary()
    assert summary["loop"] == "closed" and summary["mean_replans"] > 0 and summary["disturbed"]
    assert closed.successes > opened.successes
    header = markdown_table([opened, closed]).splitlines()
    assert "replans/ep" in header[0] and "| kinematic | " in header[2] and "| kinematic (closed loop) |" in header[3]
    out = tmp_path / "run"
    flags = ["eval", "--suite", "disturbed-300", "--policy", "oracle", "--closed-loop", "--judge", "kinematic"]
    assert main([*flags, "--episodes", "12", "--out", str(out)]) == 0
    run = json.loads((out / "results.json").read_text())["runs"][0]
    assert run["summary"]["loop"] == "closed" and "turns" in run["episodes"][0]
    assert main([*flags, "--episodes", "3", "--slip", "2", "--out", str(out)]) != 0
    assert "slip rate must be a number in [0, 1]" in capsys.readouterr().err


def test_physics_recovers_from_a_slip():
    """One physics episode: the cube slips out of the closed fingers, the loop plans again."""
    draws = Disturbances(slip=1.0)
    record = closed_loop_episode(SCENE, PLACE, ORACLE, judge="physics", disturbances=draws)
    assert record["statuses"][4] == "dropped" and record["replans"] == 1
    assert record["success"], record["reason"]


def test_the_env_re_encodes_the_observed_scene():
    import gymnasium

    import alphaspace.sim  # noqa: F401  (registers the environment)

    env = gymnasium.make("alphaspace/Manipulation-v0", observe_scene=True)
    first, _ = env.reset(options={"scene": SCENE, "task": PLACE})
    infos, observation = [], first
    for action in plan(SCENE, PLACE).actions:
        observation, _, _, _, info = env.step(np.array(action.to_list()))
        infos.append(info)
    assert infos[3]["held"] == 0 and infos[-1]["held"] is None and infos[-1]["success"]
    assert observation["prompt"] != first["prompt"]  # the cube is in the container now
    env.close()


def test_draws_are_plain_values():
    assert Disturbances(slip=1.0).draw(3) == Draws(3, 0, frozenset({SLIP}))
    assert Disturbances().draw(3) == Draws(3) and not Disturbances().active


def test_a_grasp_that_closes_on_nothing_ends_the_plan_and_is_said_invalid():
    """The fingers close beside the cube: the loop stops that plan at the empty grasp (the later
    steps would carry nothing), says the action was invalid, and the policy plans again."""
    whole = plan(SCENE, PLACE)
    beside = Plan(tuple(Action(a.x, a.y + 10, *a.to_list()[2:]) if k < 4 else a for k, a in enumerate(whole.actions)))
    record = closed_loop_episode(SCENE, PLACE, _Scripted(beside, whole))
    first = record["turns"][0]
    assert first["steps"] == 3 and "Last action is invalid. The gripper closed on nothing." in first["feedback"]
    assert record["success"] and record["replans"] == 1 and record["steps"] == 10
