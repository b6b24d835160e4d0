"""Navigation-noise study: where each controller stops being usable (table, plot; asserts nothing).

Five variants (``VARIANTS``): the aided FESO and LADRC of the defaults (FLT_OBS_SRC = 1,
told the fix's latency through FLT_FIX_DELAY as EKF2 is told EKF2_EV_DELAY), the paper's
position-only FESO and LADRC (FLT_OBS_SRC = 0 with the §11 gains of
``fcu.control.flat_gains.position_only_gains``) and ``pid_tuned``. Each is flown by the
in-process runner on three scenarios:

* ``hover``: hold 3 m in a steady 4 m/s wind from the east, 20 s (a hover reaches its noise-
  driven steady state within a few seconds; 18 s of it after the 2 s settling are measured);
* ``figure8``: the CONTROL.md §9 figure-eight under S2_moderate gusts, 60 s (the full
  reference run: it holds the yaw step at 30-36 s);
* ``jezero_survey``: the default mission's trajectory under S2_moderate, its whole 84 s;

on the nominal plant and ideal navigation plus the measurement noise of
``sim_bridge.sensors.measurement_noise`` (one case per row of ``NOISE_CASES``) and, in every
case but ``ideal``, the simulator's IMU noise on the accelerometer and the rates. Every flight
has the same seed, so the controllers meet the same gusts and the same noise draws.

Per flight: RMSE and max of the 3D error of the true position against the reference after the
first ``SETTLE_S`` (the start transient is not the noise's doing), actuator activity (mean
per-step |Δu2|, |Δu3| over the flight, rad/s²), and whether the flight diverged. A flight is
*usable* if it did not diverge and its RMSE is below ``USABLE_RMSE_M`` (see there).

    python benchmarks/noise_study.py [--out DIR] [--workers N] [--quick]

writes ``DIR/noise_study.md`` (the table) and ``DIR/noise_study.png`` (RMSE against the white
position noise per controller, log-log) and prints the table and the wall time. The full
study (180 flights, at most 7 200 s of flight: a diverged one stops early) takes about 2
minutes of wall time with 2 workers on 2 cores (110 s measured); --quick a few seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from fcu.control.flat_gains import FlatGains, position_only_gains
from fcu.guidance.reference import FlatReference, Trajectory
from sim_bridge.common.state import VehicleState
from sim_bridge.common.tracking_metrics import TrackingAccumulator
from sim_bridge.environment.gust_profile import (
    GustProfile,
    resolve_gust_profile,
    steady_wind_profile,
)
from sim_bridge.plant.actuators import ActuatorCommands
from sitl.simulation import SimulationConfig, simulate
from sitl.trajectory_files import FigureEight, resolve_trajectory

SEED = 22
RATE_HZ = 400.0  # the loop rate of CONTROL.md §9; a fix "at 400 Hz" is a fix every step
SETTLE_S = 2.0  # the start transient (trimmed hover at t = 0 meets the reference) is left out
# Usable: not diverged and RMSE below 0.1 m. 0.1 m is five times the §9 robust-case RMSE of the
# better controllers (17.5-28.7 mm, of which ~17 mm is the navigation floor), so a controller
# above it is dominated by the noise rather than by its tracking; it is also about the
# clearance a survey leg or a landing pad of a rotorcraft this size is flown with.
USABLE_RMSE_M = 0.1
HOVER_ALT_M = 3.0
HOVER_WIND_MPS = 4.0
HOVER_WIND_FROM_DEG = 90.0  # from the east: the air moves west
HOVER_DURATION_S = 20.0
FIGURE8_DURATION_S = 60.0
GUST_PROFILE = "S2_moderate"
POOL_TIMEOUT_S = 3600.0  # the full study takes minutes; an hour means something is stuck


@dataclass(frozen=True, slots=True)
class NoiseCase:
    """One noise setting; ``pos_sigma_m`` is also the x of the plot's white-noise ladder.

    ``imu`` adds the simulator's IMU noise (SIM_ACC_RND, SIM_GYR_RND) to the accelerometer
    and the rates: every case but the first has it, as a real vehicle always does.
    """

    label: str
    pos_sigma_m: float
    vel_sigma_mps: float = 0.0
    fix_rate_hz: float | None = None  # None: a fix every loop step (400 Hz)
    latency_s: float = 0.0
    imu: bool = True

    @property
    def on_ladder(self) -> bool:
        """Part of the white-position ladder (400 Hz, no latency, no velocity noise)."""
        return (
            self.imu
            and self.fix_rate_hz is None
            and self.latency_s == 0.0
            and self.vel_sigma_mps == 0.0
        )


# The one parameter table of the study (the cases).
NOISE_CASES: tuple[NoiseCase, ...] = (
    NoiseCase("ideal", 0.0, imu=False),
    NoiseCase("IMU only", 0.0),
    NoiseCase("0.1 mm", 0.1e-3),
    NoiseCase("0.5 mm", 0.5e-3),
    NoiseCase("1 mm", 1e-3),
    NoiseCase("2 mm", 2e-3),
    NoiseCase("5 mm", 5e-3),
    NoiseCase("10 mm", 10e-3),
    NoiseCase("1 cm @30 Hz", 10e-3, fix_rate_hz=30.0),
    NoiseCase("1 cm @30 Hz +30 ms", 10e-3, fix_rate_hz=30.0, latency_s=0.030),
    NoiseCase("1 cm @30 Hz +60 ms", 10e-3, fix_rate_hz=30.0, latency_s=0.060),
    NoiseCase("5 mm + 5 cm/s", 5e-3, vel_sigma_mps=0.05),
)


@dataclass(frozen=True, slots=True)
class Variant:
    """A controller as flown in the study: its registry name and, for the flat ones, which
    observers (the aided default, or the paper's position-only configuration of §11)."""

    label: str
    controller: str
    position_only: bool = False

    def gains(self, case: NoiseCase) -> FlatGains:
        """Its gains in ``case``: the aided estimator is told the fix's latency, as EKF2 is
        told EKF2_EV_DELAY; the position-only observers have no such input."""
        if self.position_only:
            return position_only_gains()
        return dataclasses.replace(FlatGains(), fix_delay_s=case.latency_s)


VARIANTS: tuple[Variant, ...] = (
    Variant("feso", "feso"),
    Variant("feso pos-only", "feso", position_only=True),
    Variant("ladrc", "ladrc"),
    Variant("ladrc pos-only", "ladrc", position_only=True),
    Variant("pid_tuned", "pid_tuned"),
)
QUICK_CASES = ("ideal", "1 cm @30 Hz +30 ms")
QUICK_VARIANTS = ("feso", "pid_tuned")
QUICK_DURATION_S = 2.5  # 0.5 s measured after the settling: enough to get finite figures


@dataclass(frozen=True, slots=True)
class Hover:
    """Hold one point for ``duration_s`` (a trajectory for the runner)."""

    pos_enu_m: tuple[float, float, float]
    duration_s: float

    def reference_at(self, t_s: float) -> FlatReference:
        return FlatReference.hold(self.pos_enu_m)


SCENARIOS = ("hover", "figure8", "jezero_survey")


def scenario(name: str) -> tuple[Trajectory, GustProfile, str, float]:
    """Trajectory, gust profile, its name and the flight's duration of scenario ``name``."""
    if name == "hover":
        wind = steady_wind_profile(HOVER_WIND_MPS, HOVER_WIND_FROM_DEG)
        hover = Hover((0.0, 0.0, HOVER_ALT_M), HOVER_DURATION_S)
        return hover, wind, f"steady {HOVER_WIND_MPS:g} m/s", HOVER_DURATION_S
    profile = resolve_gust_profile(GUST_PROFILE)
    if name == "figure8":
        return FigureEight(), profile, GUST_PROFILE, FIGURE8_DURATION_S
    trajectory = resolve_trajectory(name)
    return trajectory, profile, GUST_PROFILE, trajectory.duration_s


@dataclass(frozen=True, slots=True)
class Flight:
    scenario: str
    variant: Variant
    case: NoiseCase
    duration_s: float | None = None  # None: the scenario's own


@dataclass(frozen=True, slots=True)
class FlightResult:
    flight: Flight
    rmse_m: float  # after SETTLE_S; inf if diverged
    max_error_m: float  # after SETTLE_S; inf if diverged
    actuator_activity_rad_s2: float
    diverged: bool
    wall_time_s: float

    @property
    def usable(self) -> bool:
        return not self.diverged and self.rmse_m < USABLE_RMSE_M


class _SettledError:
    """Feeds the error after ``SETTLE_S`` to a tracking accumulator (the runner's on_step)."""

    def __init__(self, trajectory: Trajectory, dt_s: float) -> None:
        self._trajectory = trajectory
        self._dt_s = dt_s
        self._k = 0
        self.tracking = TrackingAccumulator()

    def __call__(self, truth: VehicleState, commands: ActuatorCommands) -> None:
        t = self._k * self._dt_s
        self._k += 1
        if t >= SETTLE_S:
            self.tracking.add_error(truth.pos_enu_m, self._trajectory.reference_at(t).pos_enu_m)


def fly(flight: Flight) -> FlightResult:
    trajectory, profile, profile_name, duration_s = scenario(flight.scenario)
    case = flight.case
    config = SimulationConfig(
        flight.variant.controller,
        trajectory,
        profile,
        profile_name,
        duration_s=flight.duration_s or duration_s,
        rate_hz=RATE_HZ,
        seed=SEED,
        nav_pos_noise_sigma_m=case.pos_sigma_m,
        nav_vel_noise_sigma_mps=case.vel_sigma_mps,
        nav_fix_rate_hz=case.fix_rate_hz,
        nav_latency_s=case.latency_s,
        imu_noise=case.imu,
        flat_gains=flight.variant.gains(case),
    )
    settled = _SettledError(trajectory, 1.0 / RATE_HZ)
    report = simulate(config, on_step=settled)
    figures = settled.tracking.figures()
    diverged = report.diverged or figures.diverged
    return FlightResult(
        flight,
        math.inf if diverged else figures.rmse_m,
        math.inf if diverged else figures.max_error_m,
        report.actuator_activity_rad_s2,
        diverged,
        report.wall_time_s,
    )


def _cell(result: FlightResult) -> str:
    if result.diverged:
        return "diverged"
    mark = "" if result.usable else " ✗"
    return (
        f"{1e3 * result.rmse_m:.3g} / {1e3 * result.max_error_m:.3g}"
        f" ({result.actuator_activity_rad_s2:.2g}){mark}"
    )


def usable_limit(results: Sequence[FlightResult]) -> str:
    """Largest ladder noise up to which every ladder flight is usable, and the other cases."""
    ladder = sorted(
        (r for r in results if r.flight.case.on_ladder), key=lambda r: r.flight.case.pos_sigma_m
    )
    limit = "none"
    for r in ladder:
        if not r.usable:
            break
        limit = r.flight.case.label
    others = [r.flight.case.label for r in results if not r.flight.case.on_ladder and r.usable]
    return f"{limit} (also usable: {', '.join(others) if others else 'none'})"


def format_tables(results: Sequence[FlightResult]) -> str:
    """One markdown table per scenario: a row per noise case, a column per controller."""
    out: list[str] = []
    scenarios = list(dict.fromkeys(r.flight.scenario for r in results))
    for name in scenarios:
        rows = [r for r in results if r.flight.scenario == name]
        controllers = list(dict.fromkeys(r.flight.variant.label for r in rows))
        cases = list(dict.fromkeys(r.flight.case for r in rows))
        by = {(r.flight.variant.label, r.flight.case): r for r in rows}
        out.append(f"### {name}")
        out.append("")
        out.append(
            "RMSE / max of the 3D error after the first "
            f"{SETTLE_S:g} s in mm (actuator activity |Δu| in rad/s²); "
            f"✗ = not usable (RMSE ≥ {1e3 * USABLE_RMSE_M:g} mm)."
        )
        out.append("")
        out.append("| noise | " + " | ".join(controllers) + " |")
        out.append("|---" * (len(controllers) + 1) + "|")
        for case in cases:
            cells = [_cell(by[(c, case)]) if (c, case) in by else "" for c in controllers]
            out.append(f"| {case.label} | " + " | ".join(cells) + " |")
        out.append("")
        out.append("Largest usable white position noise at 400 Hz:")
        out.append("")
        for c in controllers:
            out.append(f"* {c}: {usable_limit([r for r in rows if r.flight.variant.label == c])}")
        out.append("")
    return "\n".join(out)


def write_plot(path: Path, results: Sequence[FlightResult]) -> None:
    """RMSE against the white position noise per controller, one panel per scenario, log-log;
    a diverged flight is drawn at the top edge as an x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = list(dict.fromkeys(r.flight.scenario for r in results))
    fig, axes = plt.subplots(
        1, len(scenarios), figsize=(5 * len(scenarios), 4.2), constrained_layout=True
    )
    axes = [axes] if len(scenarios) == 1 else list(axes)
    finite = [r.rmse_m for r in results if math.isfinite(r.rmse_m) and r.rmse_m > 0.0]
    top = 2.0 * max(finite, default=1.0)
    floor_x = 0.03  # mm: where the noise-free case is drawn on the log axis
    for ax, name in zip(axes, scenarios, strict=True):
        rows = [r for r in results if r.flight.scenario == name and r.flight.case.on_ladder]
        for c in dict.fromkeys(r.flight.variant.label for r in rows):
            mine = sorted(
                (r for r in rows if r.flight.variant.label == c),
                key=lambda r: r.flight.case.pos_sigma_m,
            )
            xs = [max(1e3 * r.flight.case.pos_sigma_m, floor_x) for r in mine]
            ys = [1e3 * (r.rmse_m if math.isfinite(r.rmse_m) else top) for r in mine]
            (line,) = ax.plot(xs, ys, marker="o", label=c)
            div = [(x, y) for x, y, r in zip(xs, ys, mine, strict=True) if r.diverged]
            if div:
                ax.plot(*zip(*div, strict=True), "x", color=line.get_color(), markersize=10)
        ax.axhline(1e3 * USABLE_RMSE_M, color="grey", linestyle="--", linewidth=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(name)
        ax.set_xlabel(f"white position noise σ per axis, mm (0 drawn at {floor_x:g})")
        ax.set_ylabel("RMSE after settling, mm (x: diverged)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def flights(quick: bool) -> list[Flight]:
    if quick:
        cases = [c for c in NOISE_CASES if c.label in QUICK_CASES]
        return [
            Flight(s, v, case, QUICK_DURATION_S)
            for s in ("hover", "figure8")
            for v in VARIANTS
            if v.label in QUICK_VARIANTS
            for case in cases
        ]
    return [Flight(s, v, case) for s in SCENARIOS for v in VARIANTS for case in NOISE_CASES]


def run(todo: Sequence[Flight], workers: int) -> list[FlightResult]:
    if workers <= 1:
        return [fly(f) for f in todo]
    # longest scenarios first (SCENARIOS is in order of length), so the last flights to
    # finish are short ones and both workers stay busy to the end
    order = sorted(range(len(todo)), key=lambda i: -SCENARIOS.index(todo[i].scenario))
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        done = pool.map_async(fly, [todo[i] for i in order], chunksize=1).get(POOL_TIMEOUT_S)
    results: list[FlightResult | None] = [None] * len(todo)
    for i, r in zip(order, done, strict=True):
        results[i] = r
    return [r for r in results if r is not None]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/noise-study"), help="output dir")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--quick", action="store_true", help="a tiny subset, for a test")
    args = parser.parse_args(argv)
    todo = flights(args.quick)
    wall0 = time.perf_counter()
    results = run(todo, args.workers)
    wall = time.perf_counter() - wall0
    table = format_tables(results)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "noise_study.md").write_text(table + "\n", encoding="utf-8")
    write_plot(args.out / "noise_study.png", results)
    cpu = sum(r.wall_time_s for r in results)
    print(table)
    print(
        f"{len(results)} flights in {wall:.0f} s wall with {args.workers} workers"
        f" ({cpu:.0f} s in the flight loops); wrote {args.out}/noise_study.md and .png"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
