"""One FCU control step: reference in, rotor commands out (pure, simulated time only).

The controller exists only while there is a flight reference: it is built from the current
parameter tables when the navigator first gives a reference (take-off) and dropped when the
reference goes (on the ground idle, disarmed). So a gain or CTRL_TYPE change takes effect at
the next take-off, and an observer never integrates the ground reaction as a disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcu.control_types import Controller, ControlOutput
from fcu.controllers import make_controller
from fcu.flat_gains import FlatGains
from fcu.mixer import mix
from fcu.reference import FlatReference
from sim_bridge.actuators import ActuatorCommands
from sim_bridge.state import VehicleState
from sim_bridge.vehicle import VehicleParams

IDLE = ActuatorCommands.idle()  # rotors stopped; also what HIL_ACTUATOR_CONTROLS carries disarmed


@dataclass(frozen=True, slots=True)
class LoopOutput:
    commands: ActuatorCommands
    control: ControlOutput | None  # None when idle
    saturated: bool  # the controller or the mixer hit a limit this step


class ControlLoop:
    """Runs the selected controller and the mixer at a fixed step ``dt_s``."""

    def __init__(
        self, vehicle: VehicleParams, gains: FlatGains, controller_name: str, dt_s: float
    ) -> None:
        self.vehicle = vehicle
        self.gains = gains
        self.controller_name = controller_name
        self.dt_s = dt_s
        self.controller: Controller | None = None
        self.saturated_steps = 0
        self.tracing = False  # controllers that can explain their step do so (for the log)

    def step(
        self, t_s: float, nav: VehicleState, reference: FlatReference | None, armed: bool
    ) -> LoopOutput:
        if not armed or reference is None:
            self.controller = None
            return LoopOutput(IDLE, None, False)
        if self.controller is None:
            self.controller = make_controller(
                self.controller_name, self.vehicle, self.dt_s, self.gains
            )
            if self.tracing and hasattr(self.controller, "tracing"):
                self.controller.tracing = True
        out = self.controller.update(t_s, nav, reference)
        mixed = mix(out.inputs, nav.euler_rad, nav.euler_rate_rad_s, self.vehicle)
        saturated = any(out.saturated) or any(mixed.saturated)
        if saturated:
            self.saturated_steps += 1
        return LoopOutput(mixed.commands, out, saturated)
