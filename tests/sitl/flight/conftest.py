"""Fixtures shared by the flight modules.

``default_fly`` flies ``mars-sitl fly`` with its defaults (the bundled mission, S2 gusts, the
onboard estimator) once per controller per session, whichever module asks first: the
controller comparison (test_sitl_fly) and the navigation checks (test_sitl_navigation) read
the same flights instead of flying them twice.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest
from test_sitl_fly import FlyRun, fly


@pytest.fixture(scope="session")
def default_fly(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], FlyRun]:
    tmp = tmp_path_factory.mktemp("fly")
    flown: dict[str, FlyRun] = {}

    def run(controller: str) -> FlyRun:
        if controller not in flown:
            flown[controller] = fly(tmp, controller)
        return flown[controller]

    return run


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The suite runs on every core (pytest-xdist, ``--dist loadgroup``): the tests that read
    the session's default flights share one worker, so each flight is flown once."""
    for item in items:
        if "default_fly" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("default_fly"))
