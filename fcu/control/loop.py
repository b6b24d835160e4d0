"""One FCU control step: reference in, rotor commands out (pure, simulated time only).

The controller exists only while there is a flight reference off the ground: it is built from
the current parameter tables when the reference first leaves the ground (take-off) and dropped
when the reference goes (on the ground idle, disarmed) or when the vehicle is back on the
ground with a reference that stays there (touchdown). So a gain or CTRL_TYPE change takes effect
at the next take-off, and an observer never integrates the ground reaction as a disturbance.

Ground contact (PX4's "ground contact / maybe landed" spool-down, ArduPilot's "land complete"):
while the reference is at the ground or in its last ``GROUND_REF_M`` to it, not climbing, and
the measured altitude is within ``GROUND_CONTACT_M`` of the ground, the rotors idle. Resting on
its skids the vehicle cannot tilt or move, so the controller has nothing to do there but wind
up: hovering at the ground with the weight carried by the rotors, it skimmed and bounced on the
skids, each contact levelling it in the wind while its observers integrated a tilt that never
happened (cyclic saturated, 7 cm of downwind drift after a touchdown in the S2 gusts). The loop
leaves this state only when the reference leaves the ground; the measured altitude does not
bring it back, so navigation noise cannot toggle it.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcu.control.control_types import Controller, ControlOutput
from fcu.control.controllers import make_controller
from fcu.control.flat_gains import FlatGains
from fcu.control.mixer import mix
from fcu.guidance.reference import FlatReference
from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams

IDLE = ActuatorCommands.idle()  # rotors stopped; also what HIL_ACTUATOR_CONTROLS carries disarmed

GROUND_CONTACT_M = 0.001
"""How close (m) to the ground altitude the measured altitude must be for the vehicle to count
as down: the skids are on the ground (the simulated ground puts them exactly there), or so
close that idling the rotors adds sqrt(2 g_m h) = 0.09 m/s at most to the sink rate."""

GROUND_REF_M = 0.02
"""How close (m) to the ground a reference that is not climbing must be for a vehicle that is
down to stay down. The landing flare in a wind runs the thrust into its limit (the tilt into
the wind takes the margin), and the vehicle then sinks 1-2 cm below its reference: in the S2
gusts it met the ground with the reference still 12 mm up. Two centimetres also keeps a
vehicle hovering at 2.5 cm, or any flight, far from it."""


@fast_init
@dataclass(frozen=True, slots=True)
class LoopOutput:
    commands: ActuatorCommands
    control: ControlOutput | None  # None when idle
    saturated: bool  # the controller or the mixer hit a limit this step


class ControlLoop:
    """Runs the selected controller and the mixer at a fixed step ``dt_s``."""

    def __init__(
        self,
        vehicle: VehicleParams,
        gains: FlatGains,
        controller_name: str,
        dt_s: float,
        ground_alt_enu_m: float = 0.0,
    ) -> None:
        self.vehicle = vehicle
        self.gains = gains
        self.controller_name = controller_name
        self.dt_s = dt_s
        self.ground_alt_enu_m = ground_alt_enu_m  # the landing site, as the navigator's
        self.controller: Controller | None = None
        self.saturated_steps = 0
        self.ground_idle_steps = 0  # armed steps idled on the ground (counted, STYLE.md 7)
        self.on_ground = False  # resting on the ground with the rotors idle
        self.tracing = False  # controllers that can explain their step do so (for the log)

    def _reference_on_ground(self, reference: FlatReference) -> bool:
        """The reference is at the ground or just above it, and not climbing."""
        return (
            reference.pos_enu_m[2] - self.ground_alt_enu_m <= GROUND_REF_M
            and reference.vel_enu_mps[2] <= 0.0
        )

    def step(
        self,
        t_s: float,
        nav: VehicleState,
        reference: FlatReference | None,
        armed: bool,
        accel_frd_mps2: Vec3 | None = None,
    ) -> LoopOutput:
        """One step on the navigation solution ``nav`` and this step's accelerometer sample
        (specific force, body FRD; None when there is none)."""
        if not armed or reference is None:
            self.controller = None
            self.on_ground = False
            return LoopOutput(IDLE, None, False)
        if not self._reference_on_ground(reference):
            self.on_ground = False
        elif abs(nav.pos_enu_m[2] - self.ground_alt_enu_m) <= GROUND_CONTACT_M:
            self.on_ground = True
        if self.on_ground:
            self.controller = None
            self.ground_idle_steps += 1
            return LoopOutput(IDLE, None, False)
        if self.controller is None:
            self.controller = make_controller(
                self.controller_name, self.vehicle, self.dt_s, self.gains
            )
            if self.tracing and hasattr(self.controller, "tracing"):
                self.controller.tracing = True
        out = self.controller.update(t_s, nav, reference, accel_frd_mps2)
        mixed = mix(out.inputs, nav.euler_rad, nav.euler_rate_rad_s, self.vehicle)
        saturated = any(out.saturated) or any(mixed.saturated)
        if saturated:
            self.saturated_steps += 1
        return LoopOutput(mixed.commands, out, saturated)
