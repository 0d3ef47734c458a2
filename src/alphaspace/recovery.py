"""Recovery episodes: what a policy is shown after its plan went wrong, and the oracle's plan from there.

The closed loop (``evaluation.closed_loop``) asks a policy that keeps a history with the last
exchange: the prompt its plan was made from, that plan, then a follow-up turn
(``evaluation.closed_loop.followup_prompt``):
EB-Manipulation's feedback text after the plan ran, a blank line, and the prompt written again from
the scene observed since (the objects where they are now, a toppled one with its new height). A
recovery sample is that conversation with the oracle's answers in both assistant turns: the oracle's
plan of the episode, run by the kinematic judge under a disturbance drawn from the sample's seed
(``RECOVERY_DISTURBANCES``: the object slips from the grasp mid-transport, an object is nudged
before the grasp, the target moves once the plan is made, or the carry finds no path and the
object stays in the gripper), the feedback and the observation it left, and the oracle's plan from
that observation (``policies.OraclePolicy.replan``): from the grasp on where the observation marks
the source held (``planner.plan``, ``PlanSchema.from_grasp``). Training covers
both answers (the chat template marks every assistant turn for the loss) and never the prompts or
the feedback.

Only the first replan is kept. An episode the disturbance leaves unharmed (the first plan
succeeds) gives no recovery sample: ``recovery_turns`` returns None and the row stays an ordinary
one.
"""

from __future__ import annotations

from typing import Any

from alphaspace import tokens
from alphaspace.judging.disturbances import Disturbances
from alphaspace.tasks import Episode, Task
from alphaspace.world import Scene

# One disturbance or more fires in most episodes; each alone is enough to need a replan.
RECOVERY_DISTURBANCES = Disturbances(slip=0.5, nudge=0.4, moving_target=0.3, no_path=0.3)


def recovery_turns(
    scene: Scene, task: Task, seed: int, encoding: str, disturbances: Disturbances = RECOVERY_DISTURBANCES
) -> list[dict[str, Any]] | None:
    """The four messages of a recovery sample of the episode (``scene``, ``task``), its disturbances
    drawn from ``seed``: the prompt and the oracle's plan, the follow-up turn after that plan ran, and
    the oracle's plan from the observation; None where no replan follows."""
    from alphaspace.evaluation.closed_loop import LoopEpisode, ask, followup_prompt
    from alphaspace.policies import OraclePolicy

    oracle = OraclePolicy()
    loop = LoopEpisode.start(Episode(scene, task, seed=seed), "kinematic", disturbances)
    first_view = loop.view
    loop.take(ask(oracle, [loop])[0])
    if loop.ended:
        return None
    (replan,) = ask(oracle, [loop])
    if replan.plan is None or not replan.plan.actions:
        return None
    return [
        {"role": "user", "content": tokens.encode_prompt(first_view.scene, task.instruction, encoding)},
        {"role": "assistant", "content": loop.turns[0]["answer"]},
        {
            "role": "user",
            "content": followup_prompt(loop.turns[0]["feedback"], loop.view.scene, task.instruction, encoding),
        },
        {"role": "assistant", "content": replan.answer},
    ]
