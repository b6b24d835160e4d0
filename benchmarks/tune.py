"""Gain design by bandwidth: sweep the flat controllers' bandwidths and the PID's gains on a
training set, report the trade-off, pick the defaults, and state the chosen design's margins.

The flat controllers (CONTROL.md, the mapping in ``docs/gain_design.md``) are parametrised by
one control bandwidth per channel (FLT_XY_WC: c1 = c2 = c3 = k5 = omega_c) and one observer
bandwidth (ESO_XY_W), with the sliding gain k_s = BS_XY_KSR omega_c. The sweep flies every
candidate on the training set below with the in-process runner; LADRC always flies the FESO
candidate's gains (the same poles: the only difference is the finite-time terms). The PID is
swept over a scale of its horizontal position and velocity gains and of its attitude gain
around ``pid_tuned`` (CONTROL.md §7), so the best PID found by the same tool stands beside it.

**Training set** (none of it is in the evaluation: the bundled S1/S2/S3 profiles, seed 0, the
default mission and the hover-in-wind case of the issue are not used here):

* ``liftoff``: a 6.5 m/s steady wind hitting a level hover (the take-off's view of a side
  wind; the evaluation uses 7.3 m/s from another direction), largest horizontal drift;
* ``T1``: the figure-eight, 30 s, in a 5 m/s wind from 200 deg with 1.2 m/s Dryden turbulence
  and one 5 m/s 1-cos gust at 12 s, seed 101, IMU noise (the simulator's SIM_ACC_RND and
  SIM_GYR_RND): RMSE, actuator activity |du| (mean per-step |delta u2|, |delta u3|), saturated
  steps;
* ``T1 white``: T1 with 5 mm white position and 5 cm/s velocity noise on every 400 Hz fix;
* ``T1 30 Hz``: T1 with 1 cm white position noise on fixes at 30 Hz, 30 ms late (the aided
  estimator is told the latency, FLT_FIX_DELAY);
* ``T2 robust``: the figure-eight, 30 s, in a 3 m/s wind from 60 deg, 1.8 m/s turbulence and a
  4 m/s gust at 20 s, seed 102, with the robust case's 20 ms actuator lag, +50 % rotational
  damping and 1 cm coloured navigation error (CONTROL.md §9) and IMU noise.

**Cost** (lower is better): the geometric mean, over the five cases, of the candidate's figure
(drift or RMSE) divided by ``pid_tuned``'s on the same case. A candidate is *admissible*
when none of its flights diverged, a 9 m/s side wind hitting the level hover drifts it less
than 0.5 m (room beyond the training wind) and so does the training lift-off with every xy
control bandwidth raised by 20 % (a bandwidth margin), no case saturates more than 1 % of its steps,
and its activity with navigation noise is at most twice its activity without (IMU noise in
both). The defaults are the admissible candidate of lowest cost. No PID candidate is
admissible (navigation noise saturates its attitude loop at every gain of the grid), so the
PID reported is the stable one of lowest cost on the cases without navigation noise
(lift-off, T1, T2 robust).

**Margins** of the chosen FESO (and LADRC on its poles): the largest u2..u4 actuator lag it
tolerates and the range of true mass it tolerates (a mass error scales the thrust's effect on
every translational channel: a gain margin), each found by bisection on T1 with stability
meaning: not diverged and RMSE below 10 cm.

    python benchmarks/tune.py [--out DIR] [--workers N] [--quick]

writes ``DIR/tuning.md`` (tables and the choice) and ``DIR/tuning.png`` (the trade-off:
RMSE against activity, lift-off drift per candidate) and prints the table.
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

from fcu.control.flat_gains import FlatGains
from fcu.control.pid import PID_TUNED, PidGains
from sim_bridge.environment.gust_profile import GustEvent, GustProfile, steady_wind_profile
from sitl.simulation import SimulationConfig, SimulationReport, simulate, wind_step_in_hover
from sitl.trajectory_files import FigureEight

RATE_HZ = 400.0
FLIGHT_S = 30.0
LIFTOFF_WIND_ENU_MPS = (-1.2, 6.4, 0.0)  # 6.5 m/s, not the evaluation's (7.1, -1.6)
LIFTOFF_S = 6.0
# the robustness check of the lift-off: a stronger step (9 m/s, S3's mean wind, from a third
# direction) must not drift more than STRONG_LIFTOFF_LIMIT_M: the xy law's high bandwidths
# meet the cyclic's limit in a strong step and the step at 7 rad/s is where they start to
# tumble, so a design needs room beyond the training wind
STRONG_LIFTOFF_WIND_ENU_MPS = (6.4, 6.4, 0.0)
STRONG_LIFTOFF_LIMIT_M = 0.5
# bandwidth margin: the lift-off must stay below STRONG_LIFTOFF_LIMIT_M with every xy control
# bandwidth raised by this factor (a lighter or more effective vehicle than modelled raises
# the loop gain alike); the grid's step from 6 to 7 rad/s is where designs start to tumble
BANDWIDTH_MARGIN = 1.2
SATURATION_LIMIT = 0.01  # a case may saturate at most 1 % of its steps
ACTIVITY_RATIO_LIMIT = 2.0  # activity with navigation noise / without (IMU noise in both)
STABLE_RMSE_M = 0.1  # the margins' bisection: stable = not diverged and RMSE below this
POOL_TIMEOUT_S = 3600.0

XY_CONTROL_RAD_S = (3.0, 4.0, 5.0, 6.0, 7.0)
XY_OBSERVER_RAD_S = (8.0, 10.0, 15.0, 20.0)
SLIDING_RATIOS = (0.25, 1.0, 3.0)
PID_SCALES = (0.75, 1.0, 1.25, 1.5, 2.0)  # of MPC_XY_P, MPC_XY_VEL_P, MPC_XY_VEL_I
PID_ATTITUDE_P = (8.0, 12.0)  # MC_ROLL_P = MC_PITCH_P
QUICK_FLIGHT_S = 3.0


def _gusty(speed: float, from_deg: float, sigma: float, gust: GustEvent, seed: int) -> GustProfile:
    steady = steady_wind_profile(speed, from_deg, sigma)
    return dataclasses.replace(steady, seed=seed, events=(gust,))


def training_profiles() -> dict[str, GustProfile]:
    """The two training winds (see the module doc)."""
    return {
        "T1": _gusty(
            5.0, 200.0, 1.2, GustEvent(12.0, "1-cos", (3.0, 4.0, 0.0), 1.0, 0.5, 1.5), 101
        ),
        "T2": _gusty(
            3.0, 60.0, 1.8, GustEvent(20.0, "1-cos", (-4.0, 0.0, 0.0), 1.0, 0.5, 1.5), 102
        ),
    }


@dataclass(frozen=True, slots=True)
class Case:
    name: str
    profile: str
    noise: dict[str, object]


CASES = (
    Case("T1", "T1", {"imu_noise": True}),
    Case(
        "T1 white",
        "T1",
        {"imu_noise": True, "nav_pos_noise_sigma_m": 5e-3, "nav_vel_noise_sigma_mps": 0.05},
    ),
    Case(
        "T1 30 Hz",
        "T1",
        {
            "imu_noise": True,
            "nav_pos_noise_sigma_m": 1e-2,
            "nav_fix_rate_hz": 30.0,
            "nav_latency_s": 0.03,
        },
    ),
    Case("T2 robust", "T2", {"imu_noise": True, "robust": True}),
)


@dataclass(frozen=True, slots=True)
class Candidate:
    """One design: a controller and its gains (``pid_scale`` / ``pid_att_p`` for the PID)."""

    controller: str
    xy_control_rad_s: float = 0.0
    xy_observer_rad_s: float = 0.0
    sliding_ratio: float = 0.0
    pid_scale: float = 1.0
    pid_att_p: float = 8.0

    @property
    def label(self) -> str:
        if self.controller.startswith("pid"):
            return f"{self.controller} x{self.pid_scale:g} att {self.pid_att_p:g}"
        return (
            f"{self.controller} wc {self.xy_control_rad_s:g} wo {self.xy_observer_rad_s:g}"
            f" ksr {self.sliding_ratio:g}"
        )

    def flat_gains(self, case: Case | None = None) -> FlatGains:
        gains = FlatGains()
        if not self.controller.startswith("pid"):
            gains = dataclasses.replace(
                gains,
                xy_control_rad_s=self.xy_control_rad_s,
                eso_xy_rad_s=self.xy_observer_rad_s,
                xy_sliding_ratio=self.sliding_ratio,
            )
        if case is not None and case.noise.get("nav_latency_s"):
            gains = dataclasses.replace(gains, fix_delay_s=float(case.noise["nav_latency_s"]))
        return gains


def pid_gains(candidate: Candidate) -> PidGains:
    """The gains of a PID candidate: ``pid_tuned`` with its horizontal position and velocity
    gains scaled and its roll/pitch attitude gain set."""
    base = PID_TUNED
    s = candidate.pid_scale
    return dataclasses.replace(
        base,
        xy_pos_p_per_s=base.xy_pos_p_per_s * s,
        xy_vel_p_per_s=base.xy_vel_p_per_s * s,
        xy_vel_i_per_s2=base.xy_vel_i_per_s2 * s,
        roll_p_per_s=candidate.pid_att_p,
        pitch_p_per_s=candidate.pid_att_p,
    )


@dataclass(frozen=True, slots=True)
class Figures:
    rmse_m: float
    activity_rad_s2: float
    saturated_fraction: float
    diverged: bool


@dataclass(frozen=True, slots=True)
class Result:
    candidate: Candidate
    liftoff_m: float
    strong_liftoff_m: float
    margin_liftoff_m: float  # the training lift-off at BANDWIDTH_MARGIN x omega_c
    cases: dict[str, Figures]

    @property
    def stable(self) -> bool:
        """No flight diverged and the strong lift-off stayed within its limit."""
        return (
            math.isfinite(self.liftoff_m)
            and self.strong_liftoff_m < STRONG_LIFTOFF_LIMIT_M
            and self.margin_liftoff_m < STRONG_LIFTOFF_LIMIT_M
            and not any(f.diverged for f in self.cases.values())
        )

    @property
    def admissible(self) -> bool:
        if not self.stable:
            return False
        if any(f.saturated_fraction > SATURATION_LIMIT for f in self.cases.values()):
            return False
        clean = self.cases["T1"].activity_rad_s2
        noisy = max(self.cases["T1 white"].activity_rad_s2, self.cases["T1 30 Hz"].activity_rad_s2)
        return noisy <= ACTIVITY_RATIO_LIMIT * clean

    def figure(self, name: str) -> float:
        if name == "liftoff":
            return self.liftoff_m
        f = self.cases[name]
        return math.inf if f.diverged else f.rmse_m


FIGURE_NAMES = ("liftoff", *(c.name for c in CASES))


def _fly_case(
    candidate: Candidate, case: Case, flight_s: float, **extra: object
) -> SimulationReport:
    is_pid = candidate.controller.startswith("pid")
    config = SimulationConfig(
        candidate.controller,
        FigureEight(),
        training_profiles()[case.profile],
        case.profile,
        duration_s=flight_s,
        rate_hz=RATE_HZ,
        seed=0,  # the profiles carry their own seeds (101, 102); the noise draws use this one
        flat_gains=candidate.flat_gains(case),
        pid_gains=pid_gains(candidate) if is_pid else None,
        **case.noise,  # type: ignore[arg-type]
        **extra,  # type: ignore[arg-type]
    )
    return simulate(config)


def evaluate(args: tuple[Candidate, float]) -> Result:
    candidate, flight_s = args
    lift_s = min(LIFTOFF_S, max(flight_s, 1.0))
    is_pid = candidate.controller.startswith("pid")

    def drift(design: Candidate, wind: tuple[float, float, float]) -> float:
        return wind_step_in_hover(
            design.controller,
            design.flat_gains(),
            wind,
            lift_s,
            pid_gains=pid_gains(design) if is_pid else None,
        )

    liftoff = drift(candidate, LIFTOFF_WIND_ENU_MPS)
    strong = drift(candidate, STRONG_LIFTOFF_WIND_ENU_MPS)
    margin = 0.0
    if not is_pid:
        faster = dataclasses.replace(
            candidate, xy_control_rad_s=BANDWIDTH_MARGIN * candidate.xy_control_rad_s
        )
        margin = drift(faster, LIFTOFF_WIND_ENU_MPS)
    cases = {}
    for case in CASES:
        r = _fly_case(candidate, case, flight_s)
        cases[case.name] = Figures(
            r.rmse_m, r.actuator_activity_rad_s2, r.saturated_steps / max(r.steps, 1), r.diverged
        )
    return Result(candidate, liftoff, strong, margin, cases)


def candidates(quick: bool) -> list[Candidate]:
    """The sweep: FESO over the bandwidth grid, LADRC on every FESO pole set, the PID grid."""
    if quick:
        return [
            Candidate("feso", 6.0, 15.0, 3.0),
            Candidate("ladrc", 6.0, 15.0, 0.0),
            Candidate("pid_tuned"),
        ]
    flat = [
        Candidate(kind, wc, wo, ksr if kind == "feso" else 0.0)
        for wc in XY_CONTROL_RAD_S
        for wo in XY_OBSERVER_RAD_S
        for kind, ksr in (
            *(("feso", k) for k in SLIDING_RATIOS),
            ("ladrc", 0.0),
        )
    ]
    pid = [
        Candidate("pid_tuned", pid_scale=s, pid_att_p=a) for s in PID_SCALES for a in PID_ATTITUDE_P
    ]
    return flat + pid


def run(todo: Sequence[Candidate], flight_s: float, workers: int) -> list[Result]:
    jobs = [(c, flight_s) for c in todo]
    if workers <= 1:
        return [evaluate(j) for j in jobs]
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        return pool.map_async(evaluate, jobs, chunksize=1).get(POOL_TIMEOUT_S)


def reference(results: Sequence[Result]) -> Result:
    """``pid_tuned`` as CONTROL.md §7 defines it: the yardstick of the cost."""
    for r in results:
        c = r.candidate
        if c.controller == "pid_tuned" and c.pid_scale == 1.0 and c.pid_att_p == 8.0:
            return r
    raise ValueError("the sweep must contain pid_tuned itself")


def cost(result: Result, yardstick: Result) -> float:
    """Geometric mean of the candidate's figures over ``pid_tuned``'s (module doc)."""
    logs = []
    for name in FIGURE_NAMES:
        mine, theirs = result.figure(name), yardstick.figure(name)
        if not math.isfinite(mine):
            return math.inf
        logs.append(math.log(max(mine, 1e-9) / max(theirs, 1e-9)))
    return math.exp(sum(logs) / len(logs))


def best(results: Sequence[Result], controller: str, yardstick: Result) -> Result | None:
    pool = [r for r in results if r.candidate.controller == controller and r.admissible]
    return min(pool, key=lambda r: cost(r, yardstick), default=None)


def best_without_navigation_noise(results: Sequence[Result], yardstick: Result) -> Result | None:
    """The PID no candidate of which is admissible with navigation noise: its best stable
    candidate on the figures without navigation noise (lift-off, T1, T2 robust)."""
    names = ("liftoff", "T1", "T2 robust")

    def quiet_cost(r: Result) -> float:
        logs = [math.log(max(r.figure(n), 1e-9) / max(yardstick.figure(n), 1e-9)) for n in names]
        return math.exp(sum(logs) / len(logs))

    pool = [r for r in results if r.candidate.controller == "pid_tuned" and r.stable]
    return min(pool, key=quiet_cost, default=None)


def _stable(report: SimulationReport) -> bool:
    return not report.diverged and report.rmse_m < STABLE_RMSE_M


def _bisect(ok_at, good: float, bad: float, steps: int) -> float:  # type: ignore[no-untyped-def]
    """The last ``good`` value between ``good`` (known stable) and ``bad`` after ``steps``."""
    if ok_at(bad):
        return bad
    for _ in range(steps):
        mid = 0.5 * (good + bad)
        if ok_at(mid):
            good = mid
        else:
            bad = mid
    return good


@dataclass(frozen=True, slots=True)
class Margins:
    candidate: Candidate
    lag_s: float
    mass_min: float
    mass_max: float


def margins(args: tuple[Candidate, float]) -> Margins:
    """Tolerated actuator lag and true-mass range of ``candidate`` on T1 (module doc)."""
    candidate, flight_s = args
    case = CASES[0]

    def lag_ok(lag: float) -> bool:
        return _stable(_fly_case(candidate, case, flight_s, actuator_lag_s=lag))

    def mass_ok(scale: float) -> bool:
        return _stable(_fly_case(candidate, case, flight_s, mass_scale=scale))

    steps = 2 if flight_s < FLIGHT_S else 6
    return Margins(
        candidate,
        _bisect(lag_ok, 0.0, 0.2, steps),
        _bisect(mass_ok, 1.0, 0.2, steps),
        _bisect(mass_ok, 1.0, 2.0, steps),
    )


def _mm(value: float) -> str:
    return "diverged" if not math.isfinite(value) else f"{1e3 * value:.2f}"


def format_report(
    results: Sequence[Result], chosen: dict[str, Result], found: Sequence[Margins]
) -> str:
    yardstick = reference(results)
    head = (
        "| candidate | lift-off drift (9 m/s; at 1.2 omega_c) | "
        + " | ".join(f"{c.name} RMSE (activity, sat %)" for c in CASES)
        + " | cost | admissible |"
    )
    out = [
        "Figures in mm; activity = actuator activity (mean per-step change of u2, u3) in"
        " rad/s^2; sat = saturated steps; cost = geometric mean of the figures over"
        " pid_tuned's (lower is better).",
        "",
        head,
        "|---" * (len(CASES) + 4) + "|",
    ]
    order = sorted(results, key=lambda r: (r.candidate.controller, cost(r, yardstick)))
    for r in order:
        cells = []
        for case in CASES:
            f = r.cases[case.name]
            cells.append(
                f"{_mm(math.inf if f.diverged else f.rmse_m)} ({f.activity_rad_s2:.3g},"
                f" {100 * f.saturated_fraction:.2g})"
            )
        mark = " **chosen**" if any(r is c for c in chosen.values()) else ""
        out.append(
            f"| {r.candidate.label}{mark} | {_mm(r.liftoff_m)} ({_mm(r.strong_liftoff_m)};"
            f" {_mm(r.margin_liftoff_m)}) | "
            + " | ".join(cells)
            + f" | {cost(r, yardstick):.3g} | {'yes' if r.admissible else 'no'} |"
        )
    out += ["", "Chosen (lowest cost among the admissible candidates):", ""]
    for kind, r in chosen.items():
        out.append(f"* {kind}: {r.candidate.label}, cost {cost(r, yardstick):.3g}")
    if found:
        out += [
            "",
            "Margins on T1 (stable: not diverged and RMSE < 100 mm):",
            "",
            "| design | tolerated u2..u4 lag | true mass range (gain margin) |",
            "|---|---|---|",
        ]
        for m in found:
            out.append(
                f"| {m.candidate.label} | {1e3 * m.lag_s:.0f} ms |"
                f" {m.mass_min:.2f}-{m.mass_max:.2f} x nominal"
                f" ({20 * math.log10(1 / m.mass_min):.1f} dB up,"
                f" {20 * math.log10(m.mass_max):.1f} dB down) |"
            )
    return "\n".join(out)


def write_plot(path: Path, results: Sequence[Result], chosen: dict[str, Result]) -> None:
    """Left: T1 RMSE against activity per candidate; right: lift-off drift against omega_c."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    for kind, marker in (("feso", "o"), ("ladrc", "s"), ("pid_tuned", "^")):
        mine = [r for r in results if r.candidate.controller == kind and r.admissible]
        if not mine:
            continue
        left.scatter(
            [r.cases["T1 white"].activity_rad_s2 for r in mine],
            [1e3 * r.cases["T1 white"].rmse_m for r in mine],
            marker=marker,
            label=kind,
            alpha=0.7,
        )
        if kind != "pid_tuned":
            xs = sorted({r.candidate.xy_control_rad_s for r in mine})
            ys = [
                1e3 * min(r.liftoff_m for r in mine if r.candidate.xy_control_rad_s == x)
                for x in xs
            ]
            right.plot(xs, ys, marker=marker, label=kind)
        else:
            right.axhline(1e3 * min(r.liftoff_m for r in mine), linestyle="--", label=kind)
    for r in chosen.values():
        left.scatter(
            [r.cases["T1 white"].activity_rad_s2],
            [1e3 * r.cases["T1 white"].rmse_m],
            s=160,
            facecolors="none",
            edgecolors="k",
        )
    left.set_xlabel("actuator activity |du|, rad/s^2 (T1, 5 mm + 5 cm/s noise)")
    left.set_ylabel("RMSE, mm")
    left.set_yscale("log")
    left.grid(True, alpha=0.3)
    if left.get_legend_handles_labels()[0]:
        left.legend()
    right.set_xlabel("xy control bandwidth omega_c, rad/s")
    right.set_ylabel("lift-off drift in a 6.5 m/s side wind, mm (best omega_o)")
    right.grid(True, alpha=0.3)
    if right.get_legend_handles_labels()[0]:
        right.legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/tune"), help="output dir")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--quick", action="store_true", help="three candidates, short flights")
    args = parser.parse_args(argv)
    flight_s = QUICK_FLIGHT_S if args.quick else FLIGHT_S
    wall0 = time.perf_counter()
    results = run(candidates(args.quick), flight_s, args.workers)
    yardstick = reference(results)
    chosen = {
        kind: r
        for kind in ("feso", "ladrc", "pid_tuned")
        if (r := best(results, kind, yardstick)) is not None
    }
    if "pid_tuned" not in chosen:
        quiet = best_without_navigation_noise(results, yardstick)
        if quiet is not None:
            chosen["pid (no navigation noise)"] = quiet
    designs = [r.candidate for r in chosen.values()]
    if "feso" in chosen:  # LADRC on exactly the chosen FESO's poles, for the fair comparison
        f = chosen["feso"].candidate
        designs.append(Candidate("ladrc", f.xy_control_rad_s, f.xy_observer_rad_s, 0.0))
    designs = list(dict.fromkeys(designs))
    if args.workers <= 1:
        found = [margins((d, flight_s)) for d in designs]
    else:
        with multiprocessing.get_context("fork").Pool(args.workers) as pool:
            found = pool.map_async(margins, [(d, flight_s) for d in designs]).get(POOL_TIMEOUT_S)
    report = format_report(results, chosen, found)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "tuning.md").write_text(report + "\n", encoding="utf-8")
    write_plot(args.out / "tuning.png", results, chosen)
    print(report)
    print(
        f"{len(results)} candidates in {time.perf_counter() - wall0:.0f} s wall with"
        f" {args.workers} workers; wrote {args.out}/tuning.md and .png"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
