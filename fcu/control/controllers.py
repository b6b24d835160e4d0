"""The controller registry: one name per controller the stack can fly."""

from __future__ import annotations

from fcu.control.control_types import Controller
from fcu.control.flat_controller import FlatController
from fcu.control.flat_gains import FlatGains
from fcu.control.pid import PID_TUNED, CascadedPid, PidGains
from sim_bridge.plant.vehicle import VehicleParams

CONTROLLERS = ("feso", "ladrc", "pid", "pid_tuned")


def make_controller(
    name: str,
    vehicle: VehicleParams,
    dt_s: float,
    flat_gains: FlatGains | None = None,
    pid_gains: PidGains | None = None,
) -> Controller:
    """Build the controller called ``name`` for the nominal ``vehicle`` at step ``dt_s``;
    ``flat_gains`` / ``pid_gains`` replace the default gains of its kind (None: defaults)."""
    if name in ("feso", "ladrc"):
        return FlatController(name, vehicle, flat_gains or FlatGains(), dt_s)
    if name == "pid":
        return CascadedPid(pid_gains or PidGains(), vehicle, dt_s, name="pid")
    if name == "pid_tuned":
        return CascadedPid(pid_gains or PID_TUNED, vehicle, dt_s, name="pid_tuned")
    raise ValueError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
