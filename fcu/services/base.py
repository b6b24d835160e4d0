"""The one shape of an FCU service, the node as its services see it, and their registration.

A service handles the MAVLink message types it claims (:attr:`Service.messages`) and does its
wall-clock duties in :meth:`Service.tick`. It reaches what the services share only through
:class:`NodeContext`, the narrow view of the node below: the links and the router, sending to
the ground and STATUSTEXT (one place for both: the node), the flight log, the flight clock,
the navigation state, the counters and the cores (failure injection among them).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink2

from fcu.commander import Commander
from fcu.control.loop import ControlLoop
from fcu.fcu_params import FcuParams
from fcu.health.failure_injection import FailureInjector
from fcu.mission.failsafe import LinkWatch
from fcu.mission.navigator import Navigator, NavigatorOutput
from fcu.mission.protocol import MissionServer
from fcu.telemetry.flight_log import FlightLog
from fcu.telemetry.messages import TelemetrySnapshot
from fcu.telemetry.streams import StreamScheduler
from sim_bridge.common.state import VehicleState
from sim_bridge.wire.link import Router, UdpLink
from sim_bridge.wire.param_server import ParameterServer

AUTOPILOT_COMPONENT_ID = 1  # QGC and MAVSDK only take component 1 for the autopilot (§2.1)
# Handed to their service on arrival, whoever they are addressed to, and never logged nor
# forwarded: a signing key travels one trusted hop only (mavlink-protocol.md §4.4).
ON_ARRIVAL_ONLY = frozenset({"SETUP_SIGNING"})


@dataclass(slots=True)
class FcuCounters:
    steps: int = 0
    stalls: int = 0  # sensor frames the simulator re-sent: our answer did not reach it in time
    sim_losses: int = 0
    gcs_failsafes: int = 0
    nav_failsafes: int = 0  # estimator faults acted on in the air (FS_NAV_ACTION, IMU)
    commands: int = 0
    forwarded: int = 0
    rejected_nav: int = 0  # ODOMETRY that could not be read or was not finite: not flown on
    # the simulator's raw sensors, received and not yet used (the estimator will fuse them)
    range_samples: int = 0  # DISTANCE_SENSOR
    vio_fixes: int = 0  # ODOMETRY of estimator type VIO
    handler_errors: int = 0  # messages whose handling raised: reported, the process goes on
    signing_changes: int = 0  # keys installed or removed by SETUP_SIGNING
    setup_signing_refused: int = 0  # SETUP_SIGNING not for us, untrusted, or malformed


@dataclass(frozen=True, slots=True)
class FcuLinks:
    hil: UdpLink
    gcs: UdpLink
    api: UdpLink

    def ground(self) -> tuple[UdpLink, UdpLink]:
        return (self.gcs, self.api)

    def all(self) -> tuple[UdpLink, UdpLink, UdpLink]:
        return (self.hil, self.gcs, self.api)


class Service(Protocol):
    """One protocol of the FCU's MAVLink module.

    The node hands :meth:`handle` each message from a ground link whose type is in
    :attr:`messages` once it is logged and forwarded, and only when it is addressed to this
    vehicle's autopilot or to all (a type in ``ON_ARRIVAL_ONLY`` comes on arrival instead,
    unlogged, and the service checks the addressee itself). ``now_s`` is the wall clock
    (``time.perf_counter``) of its arrival. :meth:`tick` runs at most once a millisecond (wall
    clock), in the order the services were registered; it may do nothing.
    """

    messages: frozenset[str]  # the MAVLink message types it handles

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None: ...

    def tick(self, now_s: float) -> None: ...


class NodeContext(Protocol):
    """What the services may use of the node (fcu.fcu_node.FcuNode), and nothing else."""

    system_id: int
    links: FcuLinks
    router: Router
    flight_log: FlightLog | None
    counters: FcuCounters
    # the cores
    params: ParameterServer
    missions: MissionServer
    navigator: Navigator
    streams: StreamScheduler
    commander: Commander
    loop: ControlLoop
    gcs_watch: LinkWatch
    sim_watch: LinkWatch
    failures: FailureInjector  # MAV_CMD_INJECT_FAILURE: the failures in force
    # the navigation state: the last good ODOMETRY (None before) and the navigator's last step
    nav: VehicleState | None
    nav_out: NavigatorOutput | None
    sys_status_due: bool  # the health changed: SYS_STATUS out of its 1 Hz turn

    @property
    def t_s(self) -> float:
        """The flight clock: simulated seconds since the first arming, 0 before."""
        ...

    @property
    def fcu_params(self) -> FcuParams: ...

    def start_flight_clock(self) -> None:
        """The vehicle is armed: the flight clock starts now if it has not yet."""
        ...

    def send_ground(self, msg: mavlink2.MAVLink_message) -> None:
        """``msg`` to every ground link, and into the log."""
        ...

    def status(self, severity: int, text: str) -> None:
        """A sentence to the ground links as STATUSTEXT (chunked), and into the log."""
        ...

    def internal_error(self, kind: str, exc: Exception) -> None:
        """Count and report a failure handling ``kind``; the FCU goes on."""
        ...

    def snapshot(self) -> TelemetrySnapshot:
        """The vehicle now, for the telemetry builders."""
        ...

    def sim_data_waiting(self) -> bool:
        """Something from the simulator waits in the HIL socket, unread."""
        ...


class Registry:
    """The services of one node: which handles each message type, and their duties in order."""

    def __init__(self, services: Iterable[Service] = ()) -> None:
        self.services: list[Service] = []
        self.handlers: dict[str, Service] = {}
        for service in services:
            self.add(service)

    def add(self, service: Service) -> None:
        """Register ``service``; a message type another service claims is refused."""
        taken = sorted(kind for kind in service.messages if kind in self.handlers)
        if taken:
            owners = ", ".join(f"{kind} by {type(self.handlers[kind]).__name__}" for kind in taken)
            raise ValueError(f"{type(service).__name__} claims what is claimed: {owners}")
        self.services.append(service)
        for kind in service.messages:
            self.handlers[kind] = service

    def tick(self, now_s: float) -> None:
        for service in self.services:
            service.tick(now_s)
