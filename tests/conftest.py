import os

import numpy as np
import pytest

from optima.config import ScenarioConfig
from optima.sim.geometry import TURN_LEFT, TURN_RIGHT, TURN_STRAIGHT, build_intersection

# tests/compose builds an image and runs containers: `make test-compose` runs it, `make test` does not
collect_ignore = [] if os.environ.get("OPTIMA_TEST_COMPOSE") == "1" else ["compose"]


@pytest.fixture(scope="session")
def geo():
    return build_intersection(ScenarioConfig())


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def route_id(geo, arm: int, lane: int, turn: str) -> int:
    turns = {"left": TURN_LEFT, "straight": TURN_STRAIGHT, "right": TURN_RIGHT}
    return geo.routes.route_of[arm, lane, turns[turn]]
