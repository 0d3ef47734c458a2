"""The closed loop, EB-Manipulation's protocol (``docs``: REFERENCE §3): the policy plans from the
scene and the instruction; the plan runs a step at a time on a judge's episode
(``judging.outcome.SteppedEpisode``); after the whole plan, or at its first failed action (a status
other than ``reached``), the loop gives EB-style feedback text (``feedback_text``) and a fresh
observation (the scene read back from the judge, the same ``Scene`` type, the objects in the same
order, the held object and the toppled ones marked), and the policy may plan again from it, up to
``MAX_STEPS`` (15) actions in all.

After a plan the judge does what it does after any plan (``finish``: the physics judge withdraws
its tool and lets the scene settle) and gives its verdict; where the loop goes on, the kinematic
hand then lifts as the physics one did (``KinematicEpisode.withdraw``), so that the next plan starts
clear of the table.

An episode ends (``ended``) on ``success``, at the ``step-limit``, when the policy is ``done`` (an
empty plan, or a refusal), when it answers a failing plan a third time from the same observation
after it failed the same way twice (``no-progress``: it is not run again; a plan may fail once by
chance, a slip, and be tried again), or when its answer is ``lost`` (a timeout or an API error: the
request got no answer).

**A malformed answer mid-episode** follows EB's rule: a format error on that turn, counted
(``format_errors``), and one random in-range action runs in its place (drawn from the episode's
seed and the turn), after which the loop goes on; the first turn is no exception.

Asking again: a policy with ``replan_batch`` (the oracle: ``policies.OraclePolicy.replan``) is given
the observation itself ((``Observation``, task) pairs), so it knows what the gripper holds; a policy
that keeps a conversation (``answer_conversations``: a model) is given the last exchange and a
follow-up turn, the feedback text and the prompt of the observed scene (``history``, as the
recovery samples of ``alphaspace.recovery`` train it), unless ``chat`` is off; any other is asked as
on the first turn, with the observed scene. A text answer may then have any number of steps, and one
with no steps is done. The feedback text is recorded with each turn.

Disturbances (``judging.disturbances``) wrap the judge's episode; the observation the policy is
shown is jittered where ``noise`` fires, the judge's state never is. Episodes run in batches of
``batch_size`` in this process, turn by turn, so that a policy answers a batch at once; the judge
runs here too (no worker processes: an episode's state lives between turns).
"""

from __future__ import annotations

import random
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from tqdm import tqdm

from alphaspace import tokens
from alphaspace.errors import ParseError, PolicyError
from alphaspace.judging.disturbances import Disturbances, DisturbedEpisode, Draws
from alphaspace.judging.outcome import (
    EMPTY_GRASP,
    MAX_STEPS,
    REACHED,
    Observation,
    Outcome,
    StepFeedback,
    SteppedEpisode,
)
from alphaspace.policies import Response, respond
from alphaspace.tasks import Episode, Impossible, Task
from alphaspace.world import GRID_SIZE, MAX_ROTATION, MAX_Z, Action, Plan, Refusal, Scene

SUCCESS, STEP_LIMIT, DONE, NO_PROGRESS, LOST = "success", "step-limit", "done", "no-progress", "lost"
ENDINGS = (SUCCESS, STEP_LIMIT, DONE, NO_PROGRESS, LOST)
_REACHED_PREFIX = re.compile(r"^Reached \[[^\]]*\]\.\s*")
_THINK = re.compile(r"^\s*<think>.*?</think>", re.DOTALL)


FEEDBACK_OPENING = "You are currently performing the task intended to "


def failed(step: StepFeedback) -> bool:
    """Whether a step ends its plan in the closed loop: its status is not ``reached``, or it closed
    the gripper on nothing (``EMPTY_GRASP``: a gripper's width tells it, and every later step of a
    pick would carry nothing)."""
    return step.status != REACHED or step.message.endswith(EMPTY_GRASP)


def feedback_text(instruction: str, steps: int, last: StepFeedback | None, reward: float) -> str:
    """EB-Manipulation's feedback after a plan: the task (lower case, its final period added where it
    has none), the steps executed so far, whether the last action was valid (else its reason), the
    reward (1.0 on success, else 0.0; EB's -1 for an invalid action is not kept, nor its missing
    space before the reward)."""
    task = instruction.strip()
    if not task.endswith((".", "!", "?")):
        task += "."
    text = f"{FEEDBACK_OPENING}{task.lower()} At this moment, you have completed executing {steps} steps. "
    if last is None or not failed(last):
        text += "Last action is valid. "
    else:
        reason = _REACHED_PREFIX.sub("", last.message).rstrip(".") or last.status
        text += f"Last action is invalid. {reason}. "
    return text + f"The current reward obtained is {reward:.1f}."


def make_episode(scene: Scene, task: Task, judge: str) -> Any:
    """A judge's episode of ``scene`` and ``task``: ``kinematic`` or ``physics``."""
    if judge == "kinematic":
        from alphaspace.judging.kinematic import KinematicEpisode

        return KinematicEpisode(scene, task)
    if judge == "physics":
        from alphaspace.sim import PhysicsEpisode

        return PhysicsEpisode(scene, task)
    raise ValueError(f"judge must be 'physics' or 'kinematic', got {judge!r}")


def random_action(seed: int, turn: int) -> Action:
    """The action EB's rule runs in place of a malformed answer: in range, drawn from the episode's
    seed and the turn."""
    rng = random.Random(f"format/{seed}/{turn}")
    x, y, z = rng.randrange(GRID_SIZE), rng.randrange(GRID_SIZE), rng.randint(0, MAX_Z)
    roll, pitch, yaw = (rng.randint(0, MAX_ROTATION) for _ in range(3))
    return Action(x, y, z, roll, pitch, yaw, rng.randint(0, 1))


@dataclass
class LoopEpisode:
    """One episode in the closed loop: the judge's episode (wrapped when disturbed), what the
    policy is shown next, and the turns so far."""

    episode: Episode
    judged: SteppedEpisode | None
    draws: Draws | None
    view: Observation
    max_steps: int = MAX_STEPS
    turns: list[dict[str, Any]] = field(default_factory=list)
    ended: str = ""
    reason: str = ""
    format_errors: int = 0
    outcome: Outcome | None = None
    # The last turn's (plan, observation it was made from, its steps' feedback), and whether it
    # repeated the turn before it exactly: the same plan again is then no progress.
    last: tuple[Sequence[Any], Observation, tuple[tuple[str, str], ...]] | None = None
    repeated: bool = False
    lost: Response | None = None
    views: list[Observation] = field(default_factory=list)  # what each turn was asked from, in order

    @classmethod
    def start(
        cls, episode: Episode, judge: str, disturbances: Disturbances | None = None, max_steps: int = MAX_STEPS
    ) -> LoopEpisode:
        scene, task = episode.scene, episode.task
        draws = disturbances.draw(episode.seed) if disturbances is not None and disturbances.active else None
        first = draws.first_view(scene) if draws is not None else scene
        view = Observation(first, ())
        if isinstance(task, Impossible):
            return cls(episode, None, draws, view, max_steps)
        judged = make_episode(scene, task, judge)
        if draws is not None:
            judged = DisturbedEpisode(judged, scene, task, draws)
        return cls(episode, judged, draws, view, max_steps)

    @property
    def steps(self) -> int:
        return 0 if self.judged is None else len(self.judged.steps)  # type: ignore[attr-defined]

    def take(self, response: Response) -> None:
        """Run the turn ``response`` answers, and end the episode where the loop ends."""
        turn: dict[str, Any] = {
            "answer": response.answer,
            "plan": response.plan.to_lists() if response.plan is not None else None,
            "error_kind": response.error_kind,
            "refusal": response.refusal.reason if response.refusal else None,
            "steps": 0,
            "feedback": "",
        }
        self.turns.append(turn)
        self.views.append(self.view)
        if self.judged is None:  # a request that cannot be done: one answer, never judged
            self._end(DONE, "")
            return
        if response.error_kind == "format":
            self.format_errors += 1
            raws: Sequence[Any] = [random_action(self.episode.seed, len(self.turns))]
            turn["random_action"] = raws[0].to_list()
        elif response.error_kind is not None:
            self.lost = response
            self._end(LOST, f"{response.error_kind}: {response.error}")
            return
        elif response.plan is None or not response.plan.actions:
            said = f"refused ({response.refusal.reason})" if response.refusal else "answered done"
            self._end(DONE, f"the policy {said}")
            return
        else:
            raws = response.plan.actions
            if self.repeated and self.last is not None and self.last[:2] == (raws, self.view):
                self._end(NO_PROGRESS, "the same plan from the same observation, failing the same way twice")
                return
        judged = self.judged
        ran = len(judged.steps)  # type: ignore[attr-defined]
        feedback = None
        for raw in raws:
            if self.steps >= self.max_steps:
                break
            feedback = judged.step(raw)
            turn["steps"] += 1
            if failed(feedback):
                break
        judged.finish()
        self.outcome = judged.outcome()
        result = tuple((step.status, step.message) for step in self.outcome.steps[ran:])
        tried = (raws, self.view, result)
        self.repeated = self.last is not None and tried == self.last
        self.last = tried
        turn["feedback"] = feedback_text(
            self.episode.task.instruction, self.steps, feedback, float(self.outcome.success)
        )
        if self.outcome.success:
            self._end(SUCCESS, "")
        elif self.steps >= self.max_steps:
            self._end(STEP_LIMIT, f"{self.max_steps} steps")
        else:
            withdraw = getattr(judged, "withdraw", None)  # the kinematic hand, as physics' finish did
            if withdraw is not None:
                withdraw()
            self.view = judged.observe()

    def _end(self, ended: str, why: str) -> None:
        self.ended, self.reason = ended, why

    def record(self) -> dict[str, Any]:
        """The episode as the runner reports it: the open loop's fields (its first answer's) and the
        closed loop's (``turns``, ``replans``, ``steps``, ``ended``, ``format_errors``, the
        disturbances drawn and what they did)."""
        episode, task = self.episode, self.episode.task
        first = self.turns[0] if self.turns else {}
        impossible = isinstance(task, Impossible)
        record: dict[str, Any] = {
            "episode": episode.episode,
            "kind": task.reason if impossible else task.kind,  # type: ignore[union-attr]
            "instruction": task.instruction,
            "answer": first.get("answer", ""),
            "plan": first.get("plan"),
            "error_kind": self.lost.error_kind if self.lost is not None else None,
            "outcome": "lost" if self.lost is not None else "refused" if first.get("refusal") else "planned",
            "refusal": first.get("refusal"),
            "expected_refusal": task.reason if impossible else None,  # type: ignore[union-attr]
        }
        outcome = self.outcome
        if impossible:
            refused = first.get("refusal") is not None
            why = f"refused ({first['refusal']})" if refused else "planned a request that cannot be done"
            record.update(success=refused, reason=why, statuses=[], feedback=[])
        else:
            verdict = outcome.reason if outcome is not None else "nothing ran"
            success = self.ended == SUCCESS
            reason = verdict if success else f"{self.ended}: {self.reason}; {verdict}" if self.reason else verdict
            statuses = outcome.statuses() if outcome is not None else []
            lines = outcome.feedback if outcome is not None else []
            record.update(success=success, reason=reason, statuses=statuses, feedback=lines)
        judged = self.judged
        record.update(
            turns=self.turns,
            replans=max(0, len(self.turns) - 1),
            steps=self.steps,
            ended=self.ended,
            format_errors=self.format_errors,
            disturbances=sorted(self.draws.fires) if self.draws is not None else [],
            disturbance_notes=list(judged.events) if isinstance(judged, DisturbedEpisode) else [],
        )
        return record


def followup_prompt(feedback: str, scene: Scene, instruction: str, encoding: str) -> str:
    """A follow-up turn of the closed loop: the feedback after the last plan, a blank line, then the
    prompt of the scene as observed now."""
    return f"{feedback}\n\n{tokens.encode_prompt(scene, instruction, encoding)}"


def history(loop: LoopEpisode, encoding: str) -> list[dict[str, str]]:
    """The conversation a policy that keeps a history is asked a later turn with: the last
    exchange (the prompt of the observation it was asked from, its answer) and the follow-up turn,
    the feedback after that answer ran and the prompt of the observation now
    (``followup_prompt``), as a recovery sample of ``alphaspace.recovery`` holds them."""
    instruction = loop.episode.task.instruction
    last, view = loop.turns[-1], loop.views[-1]
    return [
        {"role": "user", "content": tokens.encode_prompt(view.scene, instruction, encoding)},
        {"role": "assistant", "content": last["answer"]},
        {"role": "user", "content": followup_prompt(last["feedback"], loop.view.scene, instruction, encoding)},
    ]


def ask(policy: Any, loops: Sequence[LoopEpisode], chat: bool = True) -> list[Response]:
    """The policy's answers for one turn of each of ``loops``: a first turn as the open loop asks
    it (``respond``), a later one with the observation (``replan_batch``), with the conversation so
    far where the policy keeps one and ``chat`` is on (``answer_conversations``: ``history``), or
    else with the observed scene as a first turn."""
    responses: list[Response | None] = [None] * len(loops)
    first = [k for k, loop in enumerate(loops) if not loop.turns]
    later = [k for k, loop in enumerate(loops) if loop.turns]
    if first:
        answered = respond(policy, [(loops[k].view.scene, loops[k].episode.task) for k in first])
        for k, response in zip(first, answered, strict=True):
            responses[k] = response
    if later:
        turns = [(loops[k].view, loops[k].episode.task) for k in later]
        if hasattr(policy, "replan_batch"):
            again = [_response(tokens.encode_answer(reply), reply) for reply in policy.replan_batch(turns)]
        elif chat and hasattr(policy, "answer_conversations"):
            conversations = [
                (history(loops[k], policy.encoding), view.scene, task)
                for k, (view, task) in zip(later, turns, strict=True)
            ]
            again = [_read(answer) for answer in policy.answer_conversations(conversations)]
        elif hasattr(policy, "answer_batch"):
            again = [_read(answer) for answer in policy.answer_batch([(v.scene, t) for v, t in turns])]
        else:
            replies = policy.plan_batch([(view.scene, task) for view, task in turns])
            again = [_response(tokens.encode_answer(reply), reply) for reply in replies]
        for k, response in zip(later, again, strict=True):
            responses[k] = response
    return [r for r in responses if r is not None]


def _response(answer: str, reply: Plan | Refusal) -> Response:
    if isinstance(reply, Refusal):
        return Response(answer, None, refusal=reply)
    return Response(answer, reply)


def _read(answer: str | PolicyError) -> Response:
    """A later turn's text answer: any number of steps; none at all (the reasoning alone) is done."""
    if isinstance(answer, PolicyError):
        return Response("", None, answer.kind, str(answer))
    if not _THINK.sub("", answer, count=1).strip():
        return Response(answer, Plan(()))
    try:
        return _response(answer, tokens.parse_reply(answer, steps=None))
    except ParseError as error:
        return Response(answer, None, "format", str(error))


@dataclass
class LoopRun:
    records: list[dict[str, Any]]
    plan_seconds: float
    judge_seconds: float


def run_closed_loop(
    episodes: Sequence[Episode],
    policy: Any,
    judge: str = "kinematic",
    disturbances: Sequence[Disturbances | None] | Disturbances | None = None,
    batch_size: int = 32,
    max_steps: int = MAX_STEPS,
    progress: bool = False,
    label: str = "closed loop",
    chat: bool = True,
) -> LoopRun:
    """Every episode in the closed loop, ``batch_size`` at a time: one record each
    (``LoopEpisode.record``), in order. ``disturbances``: one setting for every episode, or one per
    episode (None: undisturbed). ``chat``: ask a later turn with the conversation so far, where the
    policy keeps one (``ask``)."""
    if not 1 <= max_steps <= MAX_STEPS:
        raise ValueError(f"max_steps must be in [1, {MAX_STEPS}], got {max_steps}")
    settings = _settings(disturbances, len(episodes))
    records: list[dict[str, Any]] = []
    plan_seconds = judge_seconds = 0.0
    with tqdm(total=len(episodes), desc=label, unit="ep", disable=not progress) as bar:
        for start in range(0, len(episodes), batch_size):
            started = time.perf_counter()
            loops = [
                LoopEpisode.start(episode, judge, setting, max_steps)
                for episode, setting in zip(episodes[start : start + batch_size], settings[start:], strict=False)
            ]
            judge_seconds += time.perf_counter() - started
            while live := [loop for loop in loops if not loop.ended]:
                started = time.perf_counter()
                responses = ask(policy, live, chat)
                asked = time.perf_counter()
                for loop, response in zip(live, responses, strict=True):
                    loop.take(response)
                plan_seconds += asked - started
                judge_seconds += time.perf_counter() - asked
            records.extend(loop.record() for loop in loops)
            bar.update(len(loops))
    return LoopRun(records, plan_seconds, judge_seconds)


def _settings(disturbances: Sequence[Disturbances | None] | Disturbances | None, count: int) -> list[Any]:
    if disturbances is None or isinstance(disturbances, Disturbances):
        return [disturbances] * count
    if len(disturbances) != count:
        raise ValueError(f"{len(disturbances)} disturbance settings for {count} episodes")
    return list(disturbances)


def closed_loop_episode(
    scene: Scene,
    task: Task | Impossible,
    policy: Any,
    judge: str = "kinematic",
    disturbances: Disturbances | None = None,
    seed: int = 0,
    max_steps: int = MAX_STEPS,
) -> dict[str, Any]:
    """One episode in the closed loop (its record); ``seed`` draws its disturbances."""
    return run_closed_loop([Episode(scene, task, seed=seed)], policy, judge, disturbances, 1, max_steps).records[0]


def render_closed_loop(
    scene: Scene,
    task: Task,
    policy: Any,
    fires: Sequence[str],
    path: Any,
    seed: int = 0,
    camera: str = "front",
    width: int = 480,
    height: int = 360,
    fps: int = 10,
) -> dict[str, Any]:
    """One episode in the closed loop in physics with the disturbances ``fires`` (``judging.disturbances``
    names) firing, its magnitudes drawn from ``seed``, written as a GIF of every turn (a slip and the
    replan that recovers from it); the episode's record (``LoopEpisode.record``)."""
    from pathlib import Path

    from PIL import Image

    from alphaspace.judging.disturbances import KINDS
    from alphaspace.sim import PhysicsEpisode
    from alphaspace.sim.render import Camera

    unknown = sorted(set(fires) - set(KINDS))
    if unknown:
        raise ValueError(f"unknown disturbances {unknown}; known: {', '.join(KINDS)}")
    frames: list[Any] = []
    views: list[Any] = []

    def capture(simulation: Any) -> None:
        if not views:
            views.append(Camera(simulation, camera, width, height))
        frames.append(views[0].frame())

    draws = Draws(seed, 0, frozenset(fires))
    judged = DisturbedEpisode(
        PhysicsEpisode(scene, task, visual=True, on_frame=capture, frame_period=1.0 / fps), scene, task, draws
    )
    loop = LoopEpisode(Episode(scene, task, seed=seed), judged, draws, Observation(draws.first_view(scene), ()))
    while not loop.ended:
        loop.take(ask(policy, [loop])[0])
    for view in views:
        view.close()
    images = [Image.fromarray(frame) for frame in frames]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0, optimize=True)
    return loop.record()
