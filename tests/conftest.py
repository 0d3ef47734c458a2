import random

import pytest

from alphaspace.runtime import configure_process
from alphaspace.tasks import sample_episode
from alphaspace.world import get_profile

configure_process()  # the process defaults the CLI sets (alphaspace.runtime)


@pytest.fixture
def episodes():
    """A few (scene, task) pairs of every kind on both profiles."""
    rng = random.Random(1234)
    return [
        sample_episode(rng, kind, get_profile(profile), unique=unique)
        for profile in ("paper", "default")
        for kind in ("place", "stack", "move")
        for unique in (False, True)
        for _ in range(5)
    ]
