"""Executing a plan on the simulated Panda, and judging it by physics.

Each action is carried out as EB-Manipulation does: move the tool to the action's pose, then set the
gripper. A move is a straight line in Cartesian space (position interpolated linearly, orientation by
slerp, smooth-step timing at ``FREE_SPEED``, ``CARRY_SPEED`` while holding an object); every waypoint is
solved by damped-least-squares IK before the arm moves, so an unreachable pose is reported ("Could not
find a path") and nothing moves. The joints follow the waypoints through the Panda's own position
actuators; the fingers are driven only by the gripper actuator and hold objects by contact and
friction alone.

A move stops where the robot, or the object it holds, touches the table or another object it was not
touching when the move began, or presses 2 mm deeper into one it was: that is a collision. Every
action has bounded simulated time. After the last action the judge lifts the tool ``WITHDRAW_HEIGHT``
straight up (the gripper as the plan left it), lets the scene settle for ``SETTLE_TIME`` and runs the
task kind's success check.

A wipe (``tasks.wipe``) is judged against the target area's dirt spots (``shapes.dirt_spots``):
while the sponge is held, at every contact check of a move (every 10 ms: under 1 unit of travel at
the carrying speed's smooth-step peak, 0.45 m/s) and every tick of a wait, the simulator reads the
sponge's pose, its underside's centre, height above the table and yaw, and removes the spots under it
(``shapes.wiped``: none while the underside is more than ``CONTACT_TOLERANCE`` above the table).
EB-Manipulation's sensor removes spots at every simulation step; these are the same spots without
fifty bodies. A held sponge may touch the table (that is the wipe): it is no collision.

``PhysicsEpisode`` runs a plan a step at a time (``judging.outcome.SteppedEpisode``), and
``Simulation.observe`` reads the scene back from the simulator's state; ``execute`` runs a plan whole.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from alphaspace.judging.outcome import (
    COLLIDED,
    DROPPED,
    EMPTY_GRASP,
    REACHED,
    UNREACHABLE,
    Observation,
    Outcome,
    StepFeedback,
    observed_object,
    plan_steps,
    read_step,
    skipped,
    step_values,
)
from alphaspace.shapes import Point, dirt_spots, wiped
from alphaspace.sim.mapping import action_pose, to_grid
from alphaspace.sim.robot import (
    ARM_JOINTS,
    FINGER_BODIES,
    FINGER_JOINTS,
    GRIPPER_ACTUATOR,
    GRIPPER_CLOSED_CTRL,
    GRIPPER_OPEN_CTRL,
    ROBOT_BODIES,
    Kinematics,
    SimulationError,
)
from alphaspace.sim.scene import build_model, dirt_geom_name, object_body_name
from alphaspace.tasks import Task
from alphaspace.tasks.conditions import FLOOR, ROBOT, TABLE, UPRIGHT_DEGREES, ObjectPose
from alphaspace.tasks.kinds import judge
from alphaspace.world import (
    AREAS,
    CLOSED,
    DEFAULT_ORIENTATION,
    OPEN,
    SORTER,
    SPONGE,
    START_POSE,
    UNIT_METRES,
    Plan,
    Scene,
)

FREE_SPEED = 0.4  # m/s along a straight line, nothing in the fingers
CARRY_SPEED = 0.3  # m/s along a straight line while holding an object
TURN_SPEED = 1.5  # rad/s for the tool's orientation
HALF_TURN_SLACK = 0.02  # radians: a turn this close to a half turn may go the other way round
CONTROL_PERIOD = 0.02  # s between joint targets (50 Hz)
PUSH_DEPTH = 0.002  # m
# Contact checks per control tick while moving: every 10 ms, so that a fast finger is stopped a few
# millimetres into what it hits (checked only every tick, one can be pushed through a small object).
COLLISION_CHECKS_PER_TICK = 2
STILL = 1e-3  # rad: a move whose joints change less than this is no move
WAYPOINT_JUMP = 0.35  # rad: a larger joint change between waypoints means the IK branch switched
POSITION_TOLERANCE = 0.002  # m: the move has arrived
MAX_SETTLE_TIME = 0.6  # s allowed after the last waypoint to arrive
COLLISION_HOLD_TIME = 0.2  # s the arm holds still after stopping on a collision
GRIPPER_RAMP = 0.4  # s over which the finger command moves to its goal: a gentle squeeze and release
GRIPPER_TIME = 0.8  # s at most for the fingers to open or close
MIN_GRIPPER_TIME = 0.45
OPEN_LEAD = 0.005  # m: an opening finger pushes on what blocks it with about 4 N (and opens at ~8 cm/s)
FINGER_TRAVEL = 0.04  # m each finger moves from closed to open
WITHDRAW_HEIGHT = 0.10  # m the judge lifts the tool after the plan
SETTLE_TIME = 0.8  # s of simulated time before the success check
SLIP_TIME = 0.5  # s the arm holds still while a slipping object falls out of the fingers and lands
HOME_JOINTS = np.array([0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853])  # panda.xml's "home" keyframe


def dirt_area(task: Task) -> int | None:
    """The area whose dirt a simulation of ``task`` tracks: a wipe's target, or None."""
    return task.target if task.kind == "wipe" else None


@functools.lru_cache(maxsize=1)
def start_joints() -> tuple[float, ...]:
    """Arm joints of the start pose, solved once from the Menagerie's home posture."""
    from alphaspace.world import Scene as _Scene
    from alphaspace.world import SceneObject

    model = build_model(_Scene((SceneObject("red", "cube", 50, 50, 3),)))
    kinematics = Kinematics(model)
    position, rotation = action_pose(*START_POSE, *DEFAULT_ORIENTATION)
    result = kinematics.solve(position, rotation, HOME_JOINTS, iterations=300, posture=HOME_JOINTS)
    return tuple(float(v) for v in result.joints)


class Simulation:
    """One episode: a freshly built model of ``scene`` with the Panda at its start pose.

    ``on_frame``, when given, is called with the simulation every ``frame_period`` seconds of simulated
    time (for recording videos). ``dirt_area``: the index of a wipe's target area, whose dirt spots
    the held sponge wipes (``wiped`` holds those gone; a visual model draws the rest).
    """

    def __init__(
        self,
        scene: Scene,
        visual: bool = False,
        on_frame: Callable[[Simulation], None] | None = None,
        frame_period: float = 0.1,
        dirt_area: int | None = None,
    ) -> None:
        self.scene = scene
        self.model = build_model(scene, visual, dirt_area)
        self.data = mujoco.MjData(self.model)
        self.kinematics = Kinematics(self.model)
        model = self.model
        self.arm_qpos = np.array([model.joint(n).qposadr[0] for n in ARM_JOINTS])
        self.arm_actuators = np.array([model.actuator(f"actuator{i}").id for i in range(1, 8)])
        self.gripper = model.actuator(GRIPPER_ACTUATOR).id
        self.finger_qpos = np.array([model.joint(n).qposadr[0] for n in FINGER_JOINTS])
        self.tool = model.site("tool").id
        self.steps_per_tick = max(1, round(CONTROL_PERIOD / model.opt.timestep))
        # Who owns each geom: -1 robot, -2 table, -3 floor or scenery, >= 0 an object's index.
        robot_bodies = {model.body(n).id for n in (*ROBOT_BODIES, *FINGER_BODIES)}
        object_bodies = {model.body(object_body_name(i)).id: i for i in range(len(scene.objects))}
        self.owner = np.full(model.ngeom, -3)
        for geom in range(model.ngeom):
            body = int(model.geom_bodyid[geom])
            if body in robot_bodies:
                self.owner[geom] = -1
            elif body in object_bodies:
                self.owner[geom] = object_bodies[body]
        self.owner[model.geom("table").id] = -2
        self.fingers = [
            {g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(name).id} for name in FINGER_BODIES
        ]
        self.object_bodies = [model.body(object_body_name(i)).id for i in range(len(scene.objects))]
        self.object_geoms = [np.flatnonzero(model.geom_bodyid == body) for body in self.object_bodies]
        self.held: int | None = None
        self.gripper_open = True
        self.on_frame = on_frame
        self.frame_period = frame_period
        self._next_frame = 0.0
        self.spots: list[Point] = [] if dirt_area is None else list(dirt_spots(scene.objects[dirt_area]))
        self.dirt_area = dirt_area
        self.wiped: set[int] = set()
        dots = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, dirt_geom_name(k)) for k in range(len(self.spots))]
        self.dirt_geoms = [geom for geom in dots if geom >= 0]
        self.commanded = np.array(start_joints())
        self._reset()

    # -----------------------------------------------------------------------------------------
    # Low-level stepping

    def _reset(self) -> None:
        data = self.data
        data.qpos[self.arm_qpos] = self.commanded
        data.qpos[self.finger_qpos] = 0.04
        data.ctrl[self.arm_actuators] = self.commanded
        data.ctrl[self.gripper] = GRIPPER_OPEN_CTRL
        mujoco.mj_forward(self.model, data)
        self._run(0.2)  # objects settle onto the table

    def _run(self, seconds: float) -> None:
        steps = max(1, round(seconds / self.model.opt.timestep))
        if self.on_frame is None:
            mujoco.mj_step(self.model, self.data, nstep=steps)
            return
        for _ in range(steps):
            mujoco.mj_step(self.model, self.data)
            self._maybe_frame()

    def _tick(self) -> None:
        mujoco.mj_step(self.model, self.data, nstep=self.steps_per_tick)
        self._wipe()
        self._maybe_frame()

    def _wipe(self) -> None:
        """Remove the dirt spots under the held sponge's underside (a wipe's, ``shapes.wiped``)."""
        if not self.spots or self.held is None or self.scene.objects[self.held].shape != SPONGE:
            return
        body = self.object_bodies[self.held]
        x, y, bottom = to_grid(self.data.xpos[body])  # the body's origin: its underside's centre
        rotation = self.data.xmat[body].reshape(3, 3)
        degrees = math.degrees(math.atan2(rotation[1, 0], rotation[0, 0]))
        fresh = wiped(self.spots, x, y, degrees, bottom) - self.wiped
        if fresh:
            self.wiped |= fresh
            if self.dirt_geoms:  # a visual model: the wiped spots vanish from the pictures
                self.model.geom_rgba[[self.dirt_geoms[k] for k in fresh], 3] = 0.0

    def _maybe_frame(self) -> None:
        if self.on_frame is not None and self.data.time >= self._next_frame:
            self._next_frame = self.data.time + self.frame_period
            self.on_frame(self)

    # -----------------------------------------------------------------------------------------
    # State

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.site_xpos[self.tool].copy(), self.data.site_xmat[self.tool].reshape(3, 3).copy()

    def _contact_depths(self) -> dict[tuple[int, int], float]:
        """(mover, other) owner pairs in contact, where the mover is the robot (-1) or the held object,
        each with its deepest penetration (metres, positive)."""
        depths: dict[tuple[int, int], float] = {}
        if self.data.ncon == 0:
            return depths
        owners = self.owner[self.data.contact.geom]
        distances = self.data.contact.dist
        held = -1 if self.held is None else self.held
        wiping = held >= 0 and self.scene.objects[held].shape == SPONGE  # a sponge is made to meet the table
        for (a, b), distance in zip(owners.tolist(), distances.tolist(), strict=True):
            for mover, other in ((a, b), (b, a)):
                if wiping and mover == held and other == -2:
                    continue
                if mover in (-1, held) and other not in (-1, held):
                    depths[mover, other] = max(depths.get((mover, other), 0.0), -distance)
        return depths

    def _touching(self, index: int) -> tuple[str | int, ...]:
        owner = self.owner
        found: set[str | int] = set()
        for contact in self.data.contact[: self.data.ncon]:
            a, b = int(owner[contact.geom[0]]), int(owner[contact.geom[1]])
            for mine, other in ((a, b), (b, a)):
                if mine == index and other != index:
                    found.add({-1: ROBOT, -2: TABLE, -3: FLOOR}.get(other, other))
        return tuple(sorted(found, key=lambda t: (isinstance(t, int), str(t))))

    def _between_fingers(self) -> int | None:
        """The object touching both fingers, if any."""
        touched: list[set[int]] = [set(), set()]
        for contact in self.data.contact[: self.data.ncon]:
            g1, g2 = int(contact.geom[0]), int(contact.geom[1])
            for side, finger in enumerate(self.fingers):
                for mine, other in ((g1, g2), (g2, g1)):
                    if mine in finger and self.owner[other] >= 0:
                        touched[side].add(int(self.owner[other]))
        both = touched[0] & touched[1]
        return min(both) if both else None

    def final_poses(self) -> list[ObjectPose]:
        poses = []
        for index, body in enumerate(self.object_bodies):
            position = to_grid(self.data.xpos[body])
            quaternion = tuple(float(v) for v in self.data.xquat[body])
            poses.append(ObjectPose(self.scene.objects[index].name, position, quaternion, self._touching(index)))  # type: ignore[arg-type]
        return poses

    def observe(self) -> Observation:
        """The scene read back from the simulator's state, rounded as ``Observation`` says. An object
        stands at its body's origin (its bottom face's centre) and is turned as its body's x axis
        points; one that leans more than ``UPRIGHT_DEGREES`` is toppled, read at the middle of its
        axis (half its height up from the bottom face), as tall as its geoms reach from lowest to
        highest, and with the heading of its x axis for a yaw (which then says little). ``held``: the
        object touching both fingers and not the table."""
        objects, toppled = [], []
        for index, pose in enumerate(self.final_poses()):
            obj, rotation = self.scene.objects[index], pose.rotation()
            degrees = math.degrees(math.atan2(rotation[1, 0], rotation[0, 0]))
            if pose.tilt <= UPRIGHT_DEGREES:
                objects.append(observed_object(obj, pose.position[0], pose.position[1], degrees))
                continue
            toppled.append(index)
            x, y, _ = np.array(pose.position) + rotation[:, 2] * (obj.height / 2)
            objects.append(observed_object(obj, x, y, degrees, self._vertical_extent(index) / UNIT_METRES))
        held = self._between_fingers()
        if held is not None and TABLE in self._touching(held):
            held = None
        return Observation(Scene(tuple(objects), self.scene.profile, held), tuple(toppled))

    def _vertical_extent(self, index: int) -> float:
        """Metres from the lowest to the highest point of object ``index``'s geoms (boxes, cylinders
        and convex meshes, as ``sim.scene`` builds them)."""
        model, data = self.model, self.data
        lowest, highest = math.inf, -math.inf
        for geom in self.object_geoms[index]:
            up = data.geom_xmat[geom].reshape(3, 3)[2]  # the world's z in the geom's frame
            size, centre = model.geom_size[geom], float(data.geom_xpos[geom][2])
            kind = model.geom_type[geom]
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                half = float(np.abs(up) @ size)
                low, high = centre - half, centre + half
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
                half = abs(up[2]) * size[1] + size[0] * math.sqrt(max(0.0, 1 - up[2] ** 2))
                low, high = centre - half, centre + half
            else:
                mesh = model.geom_dataid[geom]
                start = model.mesh_vertadr[mesh]
                heights = centre + model.mesh_vert[start : start + model.mesh_vertnum[mesh]] @ up
                low, high = float(heights.min()), float(heights.max())
            lowest, highest = min(lowest, low), max(highest, high)
        return highest - lowest

    def _name(self, owner: int) -> str:
        return "the table" if owner == -2 else "the floor" if owner == -3 else f"the {self.scene.objects[owner].name}"

    # -----------------------------------------------------------------------------------------
    # Motion

    def plan_line(self, position: np.ndarray, rotation: np.ndarray) -> list[np.ndarray] | None:
        """Joint targets, one per control tick, for a straight line from the current tool pose; None
        when some waypoint has no IK solution on the arm's current branch."""
        start_position, start_rotation = self.kinematics.tool_pose(self.commanded)
        start_quat, goal_quat = np.zeros(4), np.zeros(4)
        mujoco.mju_mat2Quat(start_quat, start_rotation.flatten())
        mujoco.mju_mat2Quat(goal_quat, rotation.flatten())
        turn = np.zeros(3)
        mujoco.mju_subQuat(turn, goal_quat, start_quat)  # rotation vector, start frame
        path = self._line_path(start_position, start_quat, position, turn)
        angle = float(np.linalg.norm(turn))
        if path is None and abs(angle - math.pi) < HALF_TURN_SLACK:
            # A half turn may go either way round; the way the quaternions chose may take the wrist
            # past its limit (a gripper turned from yaw bin 90 to 30), the other may not.
            path = self._line_path(start_position, start_quat, position, -turn / angle * (2 * math.pi - angle))
        return path

    def _line_path(
        self, start_position: np.ndarray, start_quat: np.ndarray, position: np.ndarray, turn: np.ndarray
    ) -> list[np.ndarray] | None:
        """``plan_line``'s joint targets for one way of turning (``turn``: a rotation vector)."""
        distance = float(np.linalg.norm(position - start_position))
        speed = CARRY_SPEED if self.held is not None else FREE_SPEED
        duration = max(distance / speed, float(np.linalg.norm(turn)) / TURN_SPEED, CONTROL_PERIOD)
        ticks = max(1, math.ceil(duration / CONTROL_PERIOD))
        joints, path = self.commanded.copy(), []
        waypoint_quat, waypoint_rotation = np.zeros(4), np.zeros(9)
        for tick in range(1, ticks + 1):
            t = tick / ticks
            s = t * t * (3 - 2 * t)  # smooth start and stop
            waypoint_quat[:] = start_quat
            mujoco.mju_quatIntegrate(waypoint_quat, turn, s)
            mujoco.mju_quat2Mat(waypoint_rotation, waypoint_quat)
            target = start_position + s * (position - start_position)
            result = self.kinematics.solve(target, waypoint_rotation.reshape(3, 3), joints, iterations=60)
            if not result.converged or np.abs(result.joints - joints).max() > WAYPOINT_JUMP:
                return None
            joints = result.joints
            path.append(joints)
        return path

    def move(
        self, position: np.ndarray, rotation: np.ndarray, check_collisions: bool = True, arrive: bool = True
    ) -> tuple[str, str]:
        """Follow a straight line to the pose; ``arrive``: then wait (bounded) until the tool is there."""
        path = self.plan_line(position, rotation)
        if path is None:
            return UNREACHABLE, "Could not find a path."
        if np.abs(path[-1] - self.commanded).max() < STILL:
            check_collisions = False  # holding still (a gripper-only step) cannot collide
        already = self._contact_depths()
        checks = COLLISION_CHECKS_PER_TICK if check_collisions else 1
        steps = max(1, self.steps_per_tick // checks)
        for joints in path:
            self.data.ctrl[self.arm_actuators] = joints
            for check in range(checks):
                mujoco.mj_step(self.model, self.data, nstep=steps)
                self._wipe()
                if check == checks - 1:
                    self._maybe_frame()
                if not check_collisions:
                    continue
                # A new contact, or one the move began in pushed PUSH_DEPTH deeper, is a collision.
                new = {
                    pair
                    for pair, depth in self._contact_depths().items()
                    if pair not in already or depth > already[pair] + PUSH_DEPTH
                }
                if new:
                    self.commanded = self.data.qpos[self.arm_qpos].copy()
                    self.data.ctrl[self.arm_actuators] = self.commanded
                    self._run(COLLISION_HOLD_TIME)
                    names = sorted({self._name(other) for _, other in new})
                    return COLLIDED, f"Collided with {' and '.join(names)}."
        self.commanded = path[-1]
        waited = 0.0 if arrive else MAX_SETTLE_TIME
        while waited < MAX_SETTLE_TIME and np.linalg.norm(self.tool_pose()[0] - position) > POSITION_TOLERANCE:
            self._tick()
            waited += CONTROL_PERIOD
        return REACHED, ""

    def set_gripper(self, value: int) -> str:
        """Drive the finger actuator open or closed and wait until the fingers stop; '' or a note."""
        want_open = value == OPEN
        if want_open == self.gripper_open:
            return ""
        self.gripper_open = want_open
        start = float(self.data.ctrl[self.gripper])
        goal = GRIPPER_OPEN_CTRL if want_open else GRIPPER_CLOSED_CTRL
        elapsed = 0.0
        while elapsed < GRIPPER_TIME:
            # Ramp the command so that the squeeze builds and releases gently (no kick on release).
            command = start + (goal - start) * min(1.0, (elapsed + CONTROL_PERIOD) / GRIPPER_RAMP)
            if want_open:
                # Open until fully open or blocked (by a container's wall, say), pushing at most
                # OPEN_LEAD beyond where the fingers are, as the real hand's move command does.
                width = float(self.data.qpos[self.finger_qpos].mean())
                command = min(command, (width + OPEN_LEAD) * GRIPPER_OPEN_CTRL / FINGER_TRAVEL)
            self.data.ctrl[self.gripper] = command
            self._tick()
            elapsed += CONTROL_PERIOD
            speed = float(np.abs(self.data.qvel[self.model.joint(FINGER_JOINTS[0]).dofadr[0]]))
            if elapsed >= MIN_GRIPPER_TIME and speed < 1e-3:
                break
        if want_open:
            self.held = None
            return ""
        self.held = self._between_fingers()
        if self.held is None:
            return f" {EMPTY_GRASP}"
        return f" Grasped the {self.scene.objects[self.held].name}."

    # -----------------------------------------------------------------------------------------
    # Actions and judging

    def step(self, raw: Any, index: int) -> StepFeedback:
        action, status, message = read_step(raw)
        values = step_values(raw)
        if action is None:
            return StepFeedback(index, values, status, message)
        before = set(self.wiped)
        position, rotation = action_pose(action.x, action.y, action.z, action.roll, action.pitch, action.yaw)
        status, message = self.move(position, rotation)
        if status == REACHED:
            message = f"Reached [{action.x}, {action.y}, {action.z}]."
        if status != UNREACHABLE:
            message += self.set_gripper(action.gripper)
        if self.held is None and not self.gripper_open:
            self.held = self._between_fingers()  # an object the closed fingers took hold of since
        fresh = tuple(sorted(self.wiped - before))
        if fresh:
            message += f" Wiped {len(fresh)} dirt spot{'' if len(fresh) == 1 else 's'}."
        if self.held is not None and action.gripper == CLOSED and self._between_fingers() != self.held:
            dropped = self.scene.objects[self.held].name
            self.held = None
            return StepFeedback(index, values, DROPPED, f"{message} Dropped the {dropped}.".strip(), fresh)
        return StepFeedback(index, values, status, message, fresh)

    def slip(self) -> bool:
        """A disturbance (``judging.disturbances``): the held object falls out of the closed fingers.
        For ``SLIP_TIME`` it passes through the robot (still meeting the table and the other objects)
        while the arm holds still, then touches the robot again; ``held`` still names it, so the next
        step that keeps the gripper closed finds it gone and reports it dropped. False when nothing
        is held."""
        if self.held is None:
            return False
        geoms = self.object_geoms[self.held]
        model = self.model
        saved = model.geom_contype[geoms].copy(), model.geom_conaffinity[geoms].copy()
        # contype 0 against the robot's conaffinity, conaffinity 1 against its contype 2: no contact;
        # the table's and the objects' contype 1 still meets conaffinity 1.
        model.geom_contype[geoms], model.geom_conaffinity[geoms] = 0, 1
        self._run(SLIP_TIME)
        model.geom_contype[geoms], model.geom_conaffinity[geoms] = saved
        return True

    def move_object(self, index: int, dx: float, dy: float) -> None:
        """A disturbance: object ``index`` moves (``dx``, ``dy``) grid units on the table, at rest; an
        area moves its patch, and its dirt spots with it."""
        if self.scene.objects[index].shape == SORTER:
            raise SimulationError(f"the {self.scene.objects[index].name} is fixed to the table")
        if self.scene.objects[index].shape in AREAS:  # a fixed patch: its body moves in the model
            self.model.body_pos[self.object_bodies[index], :2] += (dx * UNIT_METRES, dy * UNIT_METRES)
            if index == self.dirt_area:
                self.spots = [(x + dx, y + dy) for x, y in self.spots]
            mujoco.mj_forward(self.model, self.data)
            return
        joint = self.model.joint(f"{object_body_name(index)}_free")
        position, velocity = joint.qposadr[0], joint.dofadr[0]
        self.data.qpos[position : position + 2] += (dx * UNIT_METRES, dy * UNIT_METRES)
        self.data.qvel[velocity : velocity + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def withdraw_and_settle(self) -> None:
        position, rotation = self.tool_pose()
        position[2] += WITHDRAW_HEIGHT
        self.move(position, rotation, check_collisions=False, arrive=False)  # the settling time follows
        self._run(SETTLE_TIME)


class PhysicsEpisode:
    """One episode judged by physics, a step at a time (``judging.outcome.SteppedEpisode``): a fresh
    ``Simulation`` of ``scene`` (built with ``visual``, ``on_frame`` and ``frame_period`` as there).
    ``execute`` is its steps in a row, then ``finish`` and ``outcome``."""

    def __init__(
        self,
        scene: Scene,
        task: Task,
        visual: bool = False,
        on_frame: Callable[[Simulation], None] | None = None,
        frame_period: float = 0.1,
    ) -> None:
        task.check(scene)
        self.scene, self.task = scene, task
        self.simulation = Simulation(
            scene, visual=visual, on_frame=on_frame, frame_period=frame_period, dirt_area=dirt_area(task)
        )
        self.steps: list[StepFeedback] = []

    def step(self, raw: Any) -> StepFeedback:
        """Run one raw action and return its feedback (kept for ``outcome``)."""
        number = len(self.steps) + 1
        feedback = skipped(number, raw) or self.simulation.step(raw, number)
        self.steps.append(feedback)
        return feedback

    def observe(self) -> Observation:
        return self.simulation.observe()

    def slip(self) -> bool:
        """A disturbance: the held object falls out of the fingers (``Simulation.slip``)."""
        return self.simulation.slip()

    def move_object(self, index: int, dx: float, dy: float) -> None:
        """A disturbance: object ``index`` moves on the table (``Simulation.move_object``)."""
        self.simulation.move_object(index, dx, dy)

    def finish(self) -> None:
        """What the judge does after a plan: lift the tool ``WITHDRAW_HEIGHT`` and let the scene
        settle for ``SETTLE_TIME`` (again at each call)."""
        self.simulation.withdraw_and_settle()

    def outcome(self) -> Outcome:
        """The verdict from the current poses (unsettled unless ``finish`` ran) and the steps run so far."""
        poses = self.simulation.final_poses()
        success, check, reason = judge(self.scene, self.task, poses, self.steps)
        return Outcome(success, check, reason, tuple(self.steps), tuple(poses), float(self.simulation.data.time))


def execute(
    scene: Scene,
    task: Task,
    plan: Plan | list[Any],
    visual: bool = False,
    on_frame: Callable[[Simulation], None] | None = None,
    frame_period: float = 0.1,
) -> Outcome:
    """Run ``plan`` for ``task`` in a fresh simulation of ``scene`` and judge the result by physics."""
    task.check(scene)
    steps = plan_steps(plan)
    episode = PhysicsEpisode(scene, task, visual=visual, on_frame=on_frame, frame_period=frame_period)
    for raw in steps:
        episode.step(raw)
    episode.finish()
    return episode.outcome()
