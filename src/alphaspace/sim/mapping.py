"""From a discrete 7-D action to a metric tool pose, and back from metres to grid units.

World frame (metres): the table top is the plane z = 0 and its front-right corner is the origin; x runs
away from the robot and y to the robot's left, exactly as the grid's x and y (see ``alphaspace.world``).

* Position: fine cell (x, y) -> its centre, ((x + 0.5) * u, (y + 0.5) * u) with u = ``UNIT_METRES``
  (5 mm), so the 100 x 100 grid covers the 0.5 m x 0.5 m table. Z -> z * u above the table: Z is the
  height of the fingertips' lowest point (Z = 0 touches the table).
* Rotation: each bin is 3 degrees, degrees = bin * 3 - 180 (EB-Manipulation's convention), read as
  extrinsic x-y-z Euler angles: R = Rz(yaw) Ry(pitch) Rx(roll). R orients the Panda hand frame, whose z
  axis points from the wrist to the fingertips and whose y axis is the fingers' closing axis. The
  default (0, 60, 90) is roll -180, pitch 0, yaw 90 degrees: the fingers point straight down and close
  along the table's x axis.
* Gripper: 1 drives the finger actuator fully open (8 cm between the pads), 0 fully closed.
"""

from __future__ import annotations

import math

import numpy as np

from alphaspace.world import UNIT_METRES

DEGREES_PER_BIN = 3
ROTATION_OFFSET_DEGREES = 180


def bin_to_degrees(value: int) -> int:
    return value * DEGREES_PER_BIN - ROTATION_OFFSET_DEGREES


def cell_centre(x: float, y: float) -> tuple[float, float]:
    """Metric (x, y) of a fine cell's centre; fractional cells are allowed."""
    return (x + 0.5) * UNIT_METRES, (y + 0.5) * UNIT_METRES


def to_grid(position: np.ndarray | tuple[float, float, float]) -> tuple[float, float, float]:
    """Metric (x, y, z) -> grid units (fine x, fine y, height), the inverse of ``cell_centre`` and Z."""
    return (
        float(position[0]) / UNIT_METRES - 0.5,
        float(position[1]) / UNIT_METRES - 0.5,
        float(position[2]) / UNIT_METRES,
    )


def euler_rotation(roll_degrees: float, pitch_degrees: float, yaw_degrees: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): extrinsic rotations about the world's x, then y, then z."""
    r, p, y = (math.radians(v) for v in (roll_degrees, pitch_degrees, yaw_degrees))
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def action_pose(x: int, y: int, z: int, roll: int, pitch: int, yaw: int) -> tuple[np.ndarray, np.ndarray]:
    """The tool pose (position in metres, 3 x 3 rotation) that a discrete action asks for."""
    px, py = cell_centre(x, y)
    rotation = euler_rotation(bin_to_degrees(roll), bin_to_degrees(pitch), bin_to_degrees(yaw))
    return np.array([px, py, z * UNIT_METRES]), rotation
