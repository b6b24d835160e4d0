"""The true plant's model errors and the navigation error as simulator parameters, end to end.

``mars-sitl run --sim-param`` starts the simulator with them; on the pad they can still be set
through the FCU's routing (component 25), in flight they are refused with the reason. The log
proves the scaled plant flew: the FCU's nominal model commands u1 = g x SIM_MASS_SCL to hover
the true vehicle (hover thrust equals m g_m), and the position the FCU was told differs from
the truth by white noise of SIM_NAV_WHITE per axis and step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, running_sitl
from test_sim_wind_params import SIM_COMPONENT, sim_param_set

from logs.reader import decode_json, open_log
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.wire.param_server import MAV_PARAM_TYPE_REAL32, decode_bytewise

pytestmark = pytest.mark.timeout(120)

MASS_SCALE = 0.85  # light enough that the nominal thrust limit (1.3 g) is far
# the robustness case's white error: the flat controllers' observers rebuild velocity from the
# measured position and do not stand much more (README, navigation noise)
WHITE_M = 5e-5
HOVER_WINDOW_S = 2.0  # the last seconds of the log, hovering at the take-off altitude


@dataclass(frozen=True, slots=True)
class FlownPlant:
    """What a SITL log says about the plant and the navigation error that flew."""

    sim_params: str  # the run metadata's record of the --sim-param values
    hover_u1_over_g: float  # median FCU collective command over g_m, last HOVER_WINDOW_S
    white_nav_sigma_m: float  # std of the nav error's second difference / sqrt(6), x and y
    steps: int


def flown_plant(log_path: Path, hover_window_s: float | None = HOVER_WINDOW_S) -> FlownPlant:
    """Read the plant from the log: the FCU's thrust command (``/fcu/ctrl/z``) and the
    position it was told (``/fcu/ctrl/xy``) against the simulator's truth at the same step.

    The white part of the navigation error dominates its second difference (the smooth part's
    acceleration moves it by nanometres over 2.5 ms steps), whose std is sqrt(6) times the
    white sigma.
    ``hover_window_s`` None takes the median thrust over the whole flight.
    """
    log = open_log(log_path)
    truth = {
        record["time_usec"]: record["pos_enu_m"]
        for record in map(decode_json, (m.data for m in log.iter_messages(["/sim/truth/state"])))
    }
    z = [decode_json(m.data) for m in log.iter_messages(["/fcu/ctrl/z"])]
    xy = [decode_json(m.data) for m in log.iter_messages(["/fcu/ctrl/xy"])]
    assert z and xy, f"no control records in {log_path}"
    end_s = z[-1]["t_s"]
    hover = [r for r in z if hover_window_s is None or r["t_s"] >= end_s - hover_window_s]
    u1 = float(np.median([r["u_thrust_mps2"] for r in hover]))
    err = np.array(
        [
            np.subtract(r["meas_pos_m"], truth[r["time_usec"]][:2])
            for r in xy
            if r["time_usec"] in truth
        ]
    )
    white = float(np.diff(err, n=2, axis=0).std() / math.sqrt(6.0))
    return FlownPlant(
        sim_params=log.metadata["run"].get("sim_params", ""),
        hover_u1_over_g=u1 / VehicleParams().gravity_mps2,
        white_nav_sigma_m=white,
        steps=len(err),
    )


def sim_param_read(gcs: GroundStation, name: str) -> float:
    gcs.mav.param_request_read_send(gcs.target_system, SIM_COMPONENT, name.encode(), -1)
    value = gcs.wait(
        "PARAM_VALUE",
        lambda m: m.param_id == name,
        timeout_s=5.0,
        what=f"the simulator's {name}",
        from_component=SIM_COMPONENT,
    )
    return decode_bytewise(value.param_value, value.param_type)


def test_ground_params_start_set_on_the_pad_and_are_refused_in_flight(tmp_path: Path) -> None:
    start = [f"--sim-param=SIM_MASS_SCL={MASS_SCALE}", f"--sim-param=SIM_NAV_WHITE={WHITE_M}"]
    # the navigation error is the simulator's solution's: flown on with --nav ideal only
    start.append("--nav=ideal")
    with running_sitl(speed="max", seed=4, log_dir=tmp_path, extra=start) as sitl:
        gcs = GroundStation(sitl)
        gcs.wait_heartbeat()
        gcs.wait("HEARTBEAT", timeout_s=5.0, what="the simulator's heartbeat", from_component=25)
        # the start values arrived: the simulator's own table says so
        assert sim_param_read(gcs, "SIM_MASS_SCL") == pytest.approx(MASS_SCALE, rel=1e-6)
        assert sim_param_read(gcs, "SIM_NAV_WHITE") == pytest.approx(WHITE_M, rel=1e-6)
        # on the pad: accepted and confirmed
        assert sim_param_set(gcs, "SIM_DAMP_SCL", 1.5, MAV_PARAM_TYPE_REAL32) == 1.5
        gcs.wait_statustext("sim: true plant mass x0.850, damping x1.500")

        assert gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert gcs.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 1.5).result == 0
        gcs.wait("LOCAL_POSITION_NED", lambda m: -m.z > 1.0, timeout_s=20.0, what="above 1 m")
        # in flight: refused with the reason, the old value echoed
        for name, old, new in (("SIM_MASS_SCL", MASS_SCALE, 1.0), ("SIM_NAV_WHITE", WHITE_M, 0.0)):
            echoed = sim_param_set(gcs, name, new, MAV_PARAM_TYPE_REAL32)
            assert echoed == pytest.approx(old, rel=1e-6), name
            gcs.wait_statustext(f"sim: {name} can only change before lift-off")
        settled = gcs.wait(
            "LOCAL_POSITION_NED",
            lambda m: abs(-m.z - 1.5) < 0.05 and abs(m.vz) < 0.05,
            timeout_s=20.0,
            what="hovering at 1.5 m",
        )
        gcs.wait(
            "LOCAL_POSITION_NED",
            lambda m: m.time_boot_ms > settled.time_boot_ms + 1000 * (HOVER_WINDOW_S + 1),
            timeout_s=20.0,
            what=f"{HOVER_WINDOW_S + 1:g} s more of hover",
        )
        gcs.close()
    assert sitl.process.returncode == 0, sitl.errors

    flown = flown_plant(sitl.log_path)
    assert flown.sim_params == f"SIM_MASS_SCL={MASS_SCALE!r} SIM_NAV_WHITE={WHITE_M!r}"
    # hover thrust = m_true g_m, commanded through the nominal model: u1 = g_m x mass scale
    assert flown.hover_u1_over_g == pytest.approx(MASS_SCALE, rel=0.02), flown
    assert flown.white_nav_sigma_m == pytest.approx(WHITE_M, rel=0.15), flown
