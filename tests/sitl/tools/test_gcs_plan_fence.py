"""``mars-gcs mission upload`` of a ``.plan`` with a geofence and rally points, as an operator
runs it against a real SITL: the fence and the rally points go up before the mission, and the
vehicle's refusal of a mission leaving the fence comes back as one sentence naming the item.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from sitl_harness import Sitl, running_sitl
from test_gcs_cli import gcs, ok

from sim_bridge.common.geodesy import LocalTangentPlane

LTP = LocalTangentPlane()


@pytest.fixture(scope="module")
def sitl() -> Iterator[Sitl]:
    with running_sitl(speed="1") as sitl:  # on the ground throughout; real time is plenty
        yield sitl


def lat_lon(east_m: float, north_m: float) -> list[float]:
    geo = LTP.to_geo((east_m, north_m, 0.0))
    return [round(geo.lat_deg, 7), round(geo.lon_deg, 7)]


def plan_file(path: Path, waypoints_en_m: list[tuple[float, float]], *, fenced: bool) -> Path:
    items = [
        {
            "type": "SimpleItem",
            "command": 16 if seq else 22,
            "frame": 3,
            "params": [0, 0, 0, None, *lat_lon(*en), 3.0],
            "autoContinue": True,
            "doJumpId": seq + 1,
        }
        for seq, en in enumerate([(0.0, 0.0), *waypoints_en_m])
    ]
    corners = [lat_lon(e, n) for e, n in ((-10, -10), (10, -10), (10, 10), (-10, 10))]
    fence = {"version": 2, "circles": [], "polygons": []}
    rally: list[list[float]] = []
    if fenced:
        fence["polygons"] = [{"inclusion": True, "version": 1, "polygon": corners}]
        rally = [[*lat_lon(5.0, 5.0), 3.0]]
    doc = {
        "fileType": "Plan",
        "version": 1,
        "mission": {"version": 2, "items": items},
        "geoFence": fence,
        "rallyPoints": {"version": 2, "points": rally},
    }
    path.write_text(json.dumps(doc))
    return path


def test_fence_and_rally_points_go_up_with_the_mission_and_bind_the_next(
    sitl: Sitl, tmp_path: Path
) -> None:
    """Given a plan with a ±10 m fence, a rally point and a mission inside, the upload says
    all three; a later plan without a fence whose waypoint is 20 m east is refused by the
    vehicle (the fence in force), exit 1, naming the item and the fence."""
    inside = plan_file(tmp_path / "inside.plan", [(5.0, 0.0)], fenced=True)
    said = ok(gcs(sitl, "mission", "upload", str(inside)))
    assert "uploaded 2 items, 4 fence items, 1 rally points" in said, said
    outside = plan_file(tmp_path / "outside.plan", [(5.0, 0.0), (20.0, 0.0)], fenced=False)
    done = gcs(sitl, "mission", "upload", str(outside))
    assert done.returncode == 1, done
    assert "MAV_MISSION_ERROR" in done.stderr and "item 2: path leaves the geofence" in done.stderr
