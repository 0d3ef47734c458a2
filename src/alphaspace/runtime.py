"""Process-wide settings, applied where a process starts, never when a module is imported.

``configure_process()`` sets each of ``PROCESS_DEFAULTS`` that the environment does not already hold:

* ``OMP_WAIT_POLICY=PASSIVE``: on a CPU shared with other work, OpenMP threads that spin while
  waiting starve each other (a 2-core training step ran 6x slower); passive waiting keeps the speed
  of an idle machine. It takes effect only before torch is first imported.
* ``MUJOCO_GL=egl``: headless rendering on the CPU (Mesa's EGL). It takes effect before mujoco is
  first imported; ``alphaspace.sim.render`` switches backends itself when mujoco came first.

The ``alphaspace`` command calls it first thing, and so do the simulator's worker processes, the
benchmark scripts and the test session. A program that imports alphaspace as a library calls it
itself (or sets the variables) if it wants these defaults.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

PROCESS_DEFAULTS = {"OMP_WAIT_POLICY": "PASSIVE", "MUJOCO_GL": "egl"}


def configure_process(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Set each process default ``environ`` (default: ``os.environ``) lacks; returns the ones set."""
    environ = os.environ if environ is None else environ
    added = {name: value for name, value in PROCESS_DEFAULTS.items() if name not in environ}
    environ.update(added)
    return added
