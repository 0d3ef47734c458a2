"""The Gymnasium environment ``alphaspace/Manipulation-v0``.

``reset(seed)`` samples a scene and a task (``kind`` and ``profile`` fixed at construction or drawn
per episode); the observation holds the prompt text (the ``desk`` encoding; the ``compact`` one for a
scene with a shape sorter, a sponge or an area, which the desk cannot write) and the structured state:
each object's colour, shape, position and height in grid units, and the task. An action is one 7-D
discrete action ``[x, y, z, roll, pitch, yaw, gripper]``; it runs in the physics simulator and its
feedback comes back in ``info``. After any step that leaves the gripper open, the task's success check
runs on a copy of the state (withdraw, settle, check): reward 1 and ``terminated`` on success. A kind
whose gripper never reopens (a wipe, its tool held: ``TaskKind.tool``) is judged after every step
from the steps so far (the spots its sponge wiped).
Episodes are truncated after ``max_steps`` (15, EB-Manipulation's limit).

With ``observe_scene=True`` the env speaks the closed loop (``evaluation.closed_loop``): the prompt
is the scene read back from the simulator (``Simulation.observe``: the same objects in the same
order, where they stand now) re-encoded after every step, so a driver that runs a plan's actions
and reads the last observation plans again from it; ``info`` says which object is held
(``held``, an index or None) and which are toppled. The EB-style feedback text and the
disturbances are the closed loop's (``evaluation``), not the env's.
"""

from __future__ import annotations

import random
from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from alphaspace.errors import SceneError
from alphaspace.judging.outcome import MAX_STEPS
from alphaspace.sim.execute import Simulation, dirt_area
from alphaspace.tasks import Task, sample_episode
from alphaspace.tasks.conditions import ROBOT
from alphaspace.tasks.kinds import get_kind, judge, task_kinds
from alphaspace.world import (
    COLORS,
    FIXTURES,
    GRID_SIZE,
    KNOWN_SHAPES,
    MAX_ROTATION,
    MAX_Z,
    PROFILES,
    WIPE_SHAPES,
    Scene,
    get_profile,
)

# Rows of the observation's object table: enough for any profile's scenes (``hard``: 10).
MAX_OBJECTS = max(profile.max_objects for profile in PROFILES.values())
OBJECT_FEATURES = ("present", "color", "shape", "x", "y", "z", "height")


class ManipulationEnv(gymnasium.Env[dict[str, Any], np.ndarray]):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012  (Gymnasium's own attribute)

    def __init__(
        self,
        kind: str | None = None,
        profile: str = "default",
        unique: bool = False,
        max_steps: int = MAX_STEPS,
        render_mode: str | None = None,
        observe_scene: bool = False,
    ) -> None:
        if kind is not None and kind not in task_kinds():
            raise ValueError(f"kind must be one of {', '.join(task_kinds())} or None, got {kind!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.kind = kind
        self.profile = get_profile(profile)
        self.unique = unique
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.observe_scene = observe_scene
        self.action_space = spaces.MultiDiscrete([GRID_SIZE, GRID_SIZE, MAX_Z + 1] + [MAX_ROTATION + 1] * 3 + [2])
        self.observation_space = spaces.Dict(
            {
                "prompt": spaces.Text(max_length=100_000, min_length=0, charset=_CHARSET),
                "objects": spaces.Box(-1000.0, 1000.0, shape=(MAX_OBJECTS, len(OBJECT_FEATURES)), dtype=np.float32),
                "task": spaces.Box(-1, GRID_SIZE, shape=(5,), dtype=np.int64),
            }
        )
        self.scene: Scene | None = None
        self.task: Task | None = None
        self.simulation: Simulation | None = None
        self.steps = 0
        self._camera: Any = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, Any], dict]:
        super().reset(seed=seed)
        options = options or {}
        if "scene" in options and "task" in options:
            self.scene, self.task = options["scene"], options["task"]
        else:
            rng = random.Random(int(self.np_random.integers(2**63)))
            kind = options.get("kind", self.kind) or rng.choice(task_kinds())
            self.scene, self.task = sample_episode(rng, kind, self.profile, self.unique)
        assert self.scene is not None and self.task is not None
        self.task.check(self.scene)
        if len(self.scene.objects) > MAX_OBJECTS:
            raise SceneError(f"the scene has {len(self.scene.objects)} objects; the observation holds {MAX_OBJECTS}")
        if self._camera is not None:
            self._camera.close()
            self._camera = None
        self.simulation = Simulation(self.scene, visual=self.render_mode is not None, dirt_area=dirt_area(self.task))
        self.steps = 0
        self.trajectory: list[Any] = []
        return self._observation(), {"instruction": self.task.instruction, "scene": self.scene.to_dict()}

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        if self.simulation is None or self.task is None or self.scene is None:
            raise RuntimeError("call reset() before step()")
        self.steps += 1
        feedback = self.simulation.step(list(np.asarray(action).tolist()), self.steps)
        self.trajectory.append(feedback)
        success, check, reason = False, "", "the gripper is closed"
        if get_kind(self.task.kind).tool is not None:  # its tool stays held: judged by what it did
            success, check, reason = judge(self.scene, self.task, self.simulation.final_poses(), self.trajectory)
        elif self.simulation.gripper_open:
            success, check, reason = self._judge_copy()
        truncated = not success and self.steps >= self.max_steps
        info: dict[str, Any] = {
            "feedback": feedback.message,
            "status": feedback.status,
            "success": success,
            "check": check,
            "reason": reason,
        }
        if self.observe_scene:
            observed = self.simulation.observe()
            info |= {"held": observed.held, "toppled": list(observed.toppled)}
            return self._observation(observed.scene), float(success), success, truncated, info
        return self._observation(), float(success), success, truncated, info

    def _judge_copy(self) -> tuple[bool, str, str]:
        """Withdraw, settle and check on a saved copy of the state, then restore it."""
        simulation = self.simulation
        assert simulation is not None and self.task is not None and self.scene is not None
        if any(ROBOT in pose.touching for pose in simulation.final_poses()[self.task.source : self.task.source + 1]):
            return False, "", "the object still touches the gripper"
        model, data = simulation.model, simulation.data
        kind = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(model, kind))
        mujoco.mj_getState(model, data, state, kind)
        saved = (simulation.commanded.copy(), simulation.held, simulation.gripper_open, simulation.on_frame)
        simulation.on_frame = None
        simulation.withdraw_and_settle()
        verdict = judge(self.scene, self.task, simulation.final_poses())
        mujoco.mj_setState(model, data, state, kind)
        mujoco.mj_forward(model, data)
        simulation.commanded, simulation.held, simulation.gripper_open, simulation.on_frame = saved
        return verdict

    def _observation(self, scene: Scene | None = None) -> dict[str, Any]:
        """The observation, its prompt written from ``scene`` (the scene read back; by default the
        episode's own)."""
        assert self.scene is not None and self.task is not None and self.simulation is not None
        from alphaspace.tokens import encode_compact, encode_desk

        objects = np.zeros((MAX_OBJECTS, len(OBJECT_FEATURES)), dtype=np.float32)
        colors, shapes = list(COLORS), list(KNOWN_SHAPES)
        for row, (obj, pose) in enumerate(zip(self.scene.objects, self.simulation.final_poses(), strict=True)):
            objects[row] = (1, colors.index(obj.color), shapes.index(obj.shape), *pose.position, obj.height)
        task = self.task
        cell = task.target_cell or (-1, -1)
        target = -1 if task.target is None else task.target
        task_vector = np.array([task_kinds().index(task.kind), task.source, target, *cell], dtype=np.int64)
        shown = scene or self.scene
        # The published desk cannot write a sorter's holes, a sponge or an area: such scenes are shown compact.
        fixtures = any(obj.shape in (*FIXTURES, *WIPE_SHAPES) for obj in shown.objects)
        prompt = (encode_compact if fixtures else encode_desk)(shown, task.instruction)
        return {"prompt": prompt, "objects": objects, "task": task_vector}

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self.simulation is None:
            return None
        from alphaspace.sim.render import Camera

        if self._camera is None:
            self._camera = Camera(self.simulation, "front", 480, 360)
        return self._camera.frame()

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None


_CHARSET = frozenset(chr(c) for c in range(32, 127)) | {"\n"}
