"""Closed-loop acceptance on the benchmark figure-eight (60 s at 400 Hz, CONTROL.md §9).

Each flight is run once per session and shared by the assertions below. The thresholds are
those of the issue; CONTROL.md §9 gives what a correct build reaches (FESO 1.2 / 3.0 / 4.1 mm,
LADRC 2.9 / 6.7 / 7.8 mm, re-tuned PID 15.6 / 23.4 / 23.5 mm RMSE on S1 / S2 / S3).
"""

from __future__ import annotations

import functools

import pytest

from sim_bridge.environment.gust_profile import resolve_gust_profile
from sitl.simulation import SimulationConfig, SimulationReport, simulate
from sitl.trajectory_files import FigureEight

PROFILES = ("S1_light", "S2_moderate", "S3_severe")


@functools.cache
def fly(controller: str, profile_name: str, robust: bool = False) -> SimulationReport:
    profile = resolve_gust_profile(profile_name)
    config = SimulationConfig(
        controller=controller,
        trajectory=FigureEight(),
        gust_profile=profile,
        gust_profile_name=profile_name,
        duration_s=60.0,
        rate_hz=400.0,
        seed=profile.seed or 0,
        robust=robust,
    )
    return simulate(config)


def describe(r: SimulationReport) -> str:
    return f"{r.controller}: RMSE {1e3 * r.rmse_m:.2f} mm, max {1e3 * r.max_error_m:.2f} mm"


def test_feso_tracks_within_5_mm_under_moderate_gusts() -> None:
    """Given the moderate profile, when the FESO controller flies the figure-eight, then the
    3D RMSE is at most 5 mm (the issue's bound; the design reaches 3.0 mm)."""
    report = fly("feso", "S2_moderate")
    assert not report.diverged, describe(report)
    assert report.sim_time_s == pytest.approx(60.0)
    assert report.rmse_m <= 5e-3, describe(report)


@pytest.mark.parametrize("profile", PROFILES)
def test_feso_beats_ladrc_beats_tuned_pid(profile: str) -> None:
    """Given each bundled profile, the RMSE orders FESO < LADRC < re-tuned PID."""
    feso, ladrc, pid = fly("feso", profile), fly("ladrc", profile), fly("pid_tuned", profile)
    order = ", ".join(describe(r) for r in (feso, ladrc, pid))
    assert feso.rmse_m < ladrc.rmse_m < pid.rmse_m, order


# the figure-eight as CONTROL.md §9 records it before the aided observers (the paper's
# position-only observers, gains of CONTROL.md §11): the new defaults must be no worse
POSITION_ONLY_FESO_RMSE_M = {"S1_light": 1.2e-3, "S2_moderate": 3.0e-3, "S3_severe": 4.1e-3}


@pytest.mark.parametrize("profile", PROFILES)
def test_feso_wins_by_the_margins_of_its_issue(profile: str) -> None:
    """Given each bundled profile, the FESO's RMSE is at most 0.75 x LADRC's (the two share
    their closed-loop and observer poles: the margin is the finite-time terms'), at most
    0.15 x the re-tuned PID's, and no worse than the position-only FESO's figure before the
    aided observers."""
    feso, ladrc, pid = fly("feso", profile), fly("ladrc", profile), fly("pid_tuned", profile)
    order = ", ".join(describe(r) for r in (feso, ladrc, pid))
    assert feso.rmse_m <= 0.75 * ladrc.rmse_m, order
    assert feso.rmse_m <= 0.15 * pid.rmse_m, order
    assert feso.rmse_m <= POSITION_ONLY_FESO_RMSE_M[profile], order


@pytest.mark.parametrize("profile", PROFILES)
def test_gusts_really_arrive(profile: str) -> None:
    """The disturbance is really there: the PX4-default cascade, which rejects it worst, is
    pushed at least 10 cm off the path (design: 274-557 mm max), so the small errors of the
    flat controllers are rejection, not calm air."""
    report = fly("pid", profile)
    assert report.max_error_m > 0.10, describe(report)


@pytest.mark.parametrize("profile", PROFILES)
def test_observer_estimates_the_disturbance(profile: str) -> None:
    """The FESO's acceleration-level disturbance estimate is within 1 % RMS of the truth
    (design: 0.12-0.24 %), and better than the LESO's (design: 0.25-0.51 %)."""
    feso, ladrc = fly("feso", profile), fly("ladrc", profile)
    assert feso.disturbance_estimate_rel_rmse is not None
    assert ladrc.disturbance_estimate_rel_rmse is not None
    assert feso.disturbance_estimate_rel_rmse < 0.01
    assert feso.disturbance_estimate_rel_rmse < ladrc.disturbance_estimate_rel_rmse


@pytest.mark.parametrize("profile", PROFILES)
def test_robust_case_feso_stays_stable_and_no_worse_than_ladrc(profile: str) -> None:
    """Given 20 ms actuator lag, +50 % rotational damping and 1 cm navigation error, the FESO
    stays stable (no divergence, RMSE below 50 mm: the navigation floor is ~17 mm) and its
    RMSE is at most LADRC's."""
    feso, ladrc = fly("feso", profile, True), fly("ladrc", profile, True)
    assert not feso.diverged, describe(feso)
    assert feso.rmse_m < 0.05, describe(feso)
    assert feso.rmse_m <= ladrc.rmse_m, f"{describe(feso)}; {describe(ladrc)}"


def test_same_seed_gives_the_same_flight() -> None:
    """Determinism: the same configuration flown twice gives identical figures."""
    first = fly("feso", "S3_severe", True)
    fly.cache_clear()
    second = fly("feso", "S3_severe", True)
    for key in ("rmse_m", "max_error_m", "disturbance_estimate_rel_rmse", "steps"):
        assert getattr(first, key) == getattr(second, key), key
