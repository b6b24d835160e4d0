"""An FCU node on loopback links, for the tests that drive its services in one process."""

from __future__ import annotations

import pytest
from fcu_loopback import loopback_link

from fcu.fcu_node import FcuLinks, FcuNode
from fcu.fcu_params import FcuParams
from sim_bridge.common.geodesy import LocalTangentPlane


@pytest.fixture
def node():
    links = FcuLinks(loopback_link("hil"), loopback_link("gcs"), loopback_link("api"))
    try:
        yield FcuNode(
            links, system_id=1, rate_hz=400.0, fcu_params=FcuParams(), ltp=LocalTangentPlane()
        )
    finally:
        for link in links.all():
            link.close()
