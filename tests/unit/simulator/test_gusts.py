"""The gust model of CONTROL.md §8: statistics, shapes and timing its parameters state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.environment.gust_profile import (
    GustEvent,
    GustProfile,
    MeanWindPoint,
    RotorFilter,
    Turbulence,
    mil_low_altitude_scale_lengths,
    resolve_gust_profile,
)
from sim_bridge.environment.gusts import GustModel, WindSample, dryden_forming_filters

DT = 1.0 / 400.0
ORIGIN = (0.0, 0.0, 0.0)


def run(model: GustModel, seconds: float) -> list[WindSample]:
    return [model.wind_at(k * DT, ORIGIN) for k in range(round(seconds / DT))]


def columns(samples: list[WindSample], field: str) -> np.ndarray:
    """One field of a series as an array (steps, 3)."""
    return np.array([getattr(s, field) for s in samples])


def raw_wind(profile: GustProfile, seconds: float) -> np.ndarray:
    """The raw wind (steps, 3) of a profile without turbulence (the seed does not matter)."""
    return columns(
        run(GustModel(profile, DT, np.random.default_rng(0)), seconds), "raw_vel_enu_mps"
    )


def profile_with(
    mean_wind: tuple[MeanWindPoint, ...] = (MeanWindPoint(0.0, (0.0, 0.0, 0.0)),),
    turbulence: Turbulence | None = None,
    events: tuple[GustEvent, ...] = (),
    rotor_filter: RotorFilter | None = None,
) -> GustProfile:
    return GustProfile(
        mean_wind=mean_wind,
        turbulence=turbulence,
        events=events,
        rotor_filter=rotor_filter or RotorFilter(),
    )


# ---------------------------------------------------------------- turbulence


def test_dryden_filters_are_scaled_to_sigma_exactly() -> None:
    """Given the S2 turbulence, when the forming filters are designed at 400 Hz, then their
    stationary output std is σ and the discrete recursion keeps that covariance (P = Φ P Φ' + Q)."""
    turbulence = resolve_gust_profile("S2_moderate").turbulence
    assert turbulence is not None
    for f, sigma in zip(
        dryden_forming_filters(turbulence, DT), turbulence.sigma_uvw_mps, strict=True
    ):
        P = f.initial_factor @ f.initial_factor.T
        Q = f.noise_factor @ f.noise_factor.T
        # a Lyapunov solve and a Van Loan exponential are accurate to ~1e-15 relative
        assert float(f.out @ P @ f.out) == pytest.approx(sigma**2, rel=1e-12)
        assert np.allclose(f.phi @ P @ f.phi.T + Q, P, rtol=0.0, atol=1e-12 * np.abs(P).max())


def test_dryden_std_matches_sigma_on_each_axis() -> None:
    """Given a steady 5 m/s wind toward north, distinct σ per axis and the MIL scale lengths at
    2 m (MEDA's wind sensor height is 1.5 m), when 2000 s are sampled at 400 Hz, then the
    turbulence has std σ_u on north (along the wind), σ_v on east (v is left of the wind, i.e.
    west) and σ_w up."""
    sigma_uvw = (1.5, 0.5, 0.75)
    lengths = mil_low_altitude_scale_lengths(2.0)  # (15.4, 15.4, 2.0) m
    turbulence = Turbulence("dryden", sigma_uvw, lengths, 5.0)
    mean = (0.0, 5.0, 0.0)
    model = GustModel(
        profile_with((MeanWindPoint(0.0, mean),), turbulence), DT, np.random.default_rng(2026)
    )
    turb = columns(run(model, 2000.0), "raw_vel_enu_mps") - np.array(mean)
    ratios = {
        "u (north)": turb[:, 1].std() / sigma_uvw[0],
        "v (east)": turb[:, 0].std() / sigma_uvw[1],
        "w (up)": turb[:, 2].std() / sigma_uvw[2],
    }
    # the sample std over a run has a relative sd of sqrt(∫ρ²dτ / (2 T_run)), with ∫ρ²dτ = T
    # for u and 0.625 T for v and w (T = L/V_ref): 2.8 % for u (T = 3.1 s), 2.2 % for v and
    # 0.6 % for w, so 10 % is more than 3.5 of them (at 36.6 m, u would only get 2.3 of them)
    for axis, ratio in ratios.items():
        assert abs(ratio - 1.0) < 0.10, f"{axis}: std/σ = {ratio:.3f}, limit ±0.10"
    # and u, v are independent: the sample correlation of two independent series has an sd of
    # sqrt(∫ρ_u ρ_v dτ / T_run) ≈ sqrt(2.5 s / 2000 s) = 0.035 here; 0.15 is 4 of them
    assert abs(np.corrcoef(turb[:, 0], turb[:, 1])[0, 1]) < 0.15


def test_turbulence_u_axis_is_east_in_calm_mean_wind() -> None:
    """Given no mean wind and turbulence only on u, then the raw wind moves only along east."""
    turbulence = Turbulence("dryden", (1.0, 0.0, 0.0), (36.6, 36.6, 5.0), 5.0)
    model = GustModel(profile_with(turbulence=turbulence), DT, np.random.default_rng(3))
    raw = columns(run(model, 20.0), "raw_vel_enu_mps")
    assert np.abs(raw[:, 0]).max() > 0.1  # there is turbulence at all (σ = 1 m/s)
    assert np.all(raw[:, 1:] == 0.0)


def test_same_seed_gives_the_identical_series_and_another_seed_does_not() -> None:
    """Given the S2 profile, when two models run 30 s (crossing block boundaries) with the same
    seed, then the series are identical sample for sample; another seed changes them."""
    profile = resolve_gust_profile("S2_moderate")
    first = run(GustModel(profile, DT, np.random.default_rng(22)), 30.0)
    again = run(GustModel(profile, DT, np.random.default_rng(22)), 30.0)
    other = run(GustModel(profile, DT, np.random.default_rng(23)), 30.0)
    assert first == again
    assert columns(first, "vel_enu_mps").tolist() != columns(other, "vel_enu_mps").tolist()


def test_the_series_does_not_depend_on_the_pattern_of_calls() -> None:
    """Given two models with the same seed, when one is called every step and the other every
    7th step with repeats and one 20 s jump, then they agree wherever both were asked."""
    profile = resolve_gust_profile("S3_severe")
    every = run(GustModel(profile, DT, np.random.default_rng(5)), 40.0)
    sparse = GustModel(profile, DT, np.random.default_rng(5))
    for k in [*range(0, 2000, 7), 2000, 2000, 10_000, 15_999]:
        assert sparse.wind_at(k * DT, (1.0, 2.0, 3.0)) == every[k]


def test_calm_profile_is_no_wind_and_draws_nothing() -> None:
    """Given the calm profile, then every sample is zero and the generator is not touched."""
    rng = np.random.default_rng(8)
    before = rng.bit_generator.state
    samples = run(GustModel(GustProfile.calm(), DT, rng), 12.0)
    assert rng.bit_generator.state == before
    assert all(s == WindSample(ORIGIN, ORIGIN, ORIGIN) for s in samples)


# ---------------------------------------------------------------- mean wind and events


def test_mean_wind_is_interpolated_and_held_outside_its_points() -> None:
    """Given points at 1 s and 3 s, then the wind holds the first before 1 s, is linear in
    between and holds the last after 3 s."""
    points = (MeanWindPoint(1.0, (1.0, 0.0, 0.0)), MeanWindPoint(3.0, (3.0, 2.0, -1.0)))
    raw = raw_wind(profile_with(points), 5.0)
    t = np.arange(len(raw)) * DT
    frac = np.clip((t - 1.0) / 2.0, 0.0, 1.0)[:, np.newaxis]
    expected = np.array([1.0, 0.0, 0.0]) + frac * np.array([2.0, 2.0, -1.0])
    # linear interpolation of numbers of order 1: a few ulps
    assert np.allclose(raw, expected, rtol=0.0, atol=1e-12)
    assert raw[0].tolist() == [1.0, 0.0, 0.0]
    assert raw[-1].tolist() == [3.0, 2.0, -1.0]


def expected_envelope(tau: float, rise: float, hold: float, fall: float | None) -> float:
    """CONTROL.md §8 written out: 1-cos build-up, hold, 1-cos decay (or hold for good)."""
    if tau < 0.0:
        return 0.0
    if tau < rise:
        return 0.5 * (1.0 - math.cos(math.pi * tau / rise))
    if fall is None or tau < rise + hold:
        return 1.0
    if tau < rise + hold + fall:
        return 0.5 * (1.0 + math.cos(math.pi * (tau - rise - hold) / fall))
    return 0.0


@pytest.mark.parametrize(
    ("rise", "hold", "fall"), [(0.5, 0.3, 0.4), (1.0, 0.0, 1.5), (0.8, 0.5, None), (0.0, 0.2, 0.3)]
)
def test_one_minus_cosine_event_has_the_stated_shape_and_peak(
    rise: float, hold: float, fall: float | None
) -> None:
    """Given one event and no turbulence, then the raw wind is amp times the 1-cos envelope at
    every step, reaches amp exactly, and is zero before the start (and after the end)."""
    amp = (2.0, -1.0, 0.5)
    event = GustEvent(1.0, "1-cos", amp, rise, hold, fall)
    raw = raw_wind(profile_with(events=(event,)), 4.0)
    expected = np.array(
        [
            [a * expected_envelope(k * DT - 1.0, rise, hold, fall) for a in amp]
            for k in range(len(raw))
        ]
    )
    # np.cos and math.cos may differ in the last ulp; amplitudes are of order 1
    assert np.allclose(raw, expected, rtol=0.0, atol=1e-12)
    peak = raw[np.argmax(np.abs(raw[:, 0]))]
    assert peak.tolist() == list(amp)
    assert np.all(raw[: round(1.0 / DT)] == 0.0)
    if fall is None:
        assert raw[-1].tolist() == list(amp)  # ramp-and-hold
    else:
        assert np.all(raw[round((1.0 + rise + hold + fall) / DT) + 1 :] == 0.0)


# ---------------------------------------------------------------- rotor-disc filter


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_rotor_filter_passes_a_constant_wind_with_unit_gain(order: int) -> None:
    """Given a constant wind and any filter order, then the rotor sees exactly that wind from
    t = 0 on (no start-up transient) and its rate of change is zero."""
    wind = (4.0, -2.0, 0.5)
    profile = profile_with((MeanWindPoint(0.0, wind),), rotor_filter=RotorFilter(order, 10.0))
    samples = run(GustModel(profile, DT, np.random.default_rng(0)), 15.0)
    vel, acc = columns(samples, "vel_enu_mps"), columns(samples, "acc_enu_mps2")
    # the steady state is exact; 15 s of recursion add rounding of ~1e-15 per step at most
    assert np.allclose(vel, wind, rtol=0.0, atol=1e-12)
    assert np.allclose(acc, 0.0, rtol=0.0, atol=1e-10)


@pytest.mark.parametrize("order", [2, 3, 4])
def test_rotor_acceleration_is_the_derivative_of_the_rotor_wind(order: int) -> None:
    """Given the S3 profile (turbulence and events), then over every step the change of the
    rotor wind equals the trapezoidal integral of acc_enu_mps2 to the rule's own error.

    Within a step the raw wind is held, so the rotor wind is smooth there, and for order >= 2
    its rate is continuous across steps: the trapezoidal rule is then accurate to dt²/12 times
    the third derivative, with no error from the roughness of the turbulence.
    """
    profile = resolve_gust_profile("S3_severe")
    profile = GustProfile(
        mean_wind=profile.mean_wind,
        turbulence=profile.turbulence,
        events=profile.events,
        rotor_filter=RotorFilter(order, 10.0),
    )
    samples = run(GustModel(profile, DT, np.random.default_rng(33)), 60.0)
    vel, acc = columns(samples, "vel_enu_mps"), columns(samples, "acc_enu_mps2")
    difference = (vel[1:] - vel[:-1]) / DT
    trapezoid = 0.5 * (acc[1:] + acc[:-1])
    error = np.abs(difference - trapezoid).max()
    # dt²/12 = 5.2e-7 s²; the third derivative within a step is ~2 ω³ |raw − first filter
    # state| and that lag stays below ~5 m/s in S3, so the rule is good to ~5e-3 m/s²; a wrong
    # rate (missing term, wrong gain) would be off by a fraction of the rates, ~1-10 m/s²
    assert error < 5e-3, f"difference quotient vs acc: {error:.2e} m/s², limit 5e-3"
    assert np.abs(acc).max() > 1.0  # the comparison is not between two zeros


def test_rotor_filter_smooths_a_step_gust() -> None:
    """Given a step gust (rise 0), then the raw wind jumps but the rotor wind is continuous
    and reaches the step only after the filter's lag (ω = 10 rad/s, order 3)."""
    event = GustEvent(1.0, "1-cos", (3.0, 0.0, 0.0), 0.0, 5.0, 0.0)
    samples = run(GustModel(profile_with(events=(event,)), DT, np.random.default_rng(0)), 3.0)
    vel, raw = columns(samples, "vel_enu_mps")[:, 0], columns(samples, "raw_vel_enu_mps")[:, 0]
    k0 = round(1.0 / DT)
    assert raw[k0] == 3.0 and raw[k0 - 1] == 0.0
    # the order-3 step response starts as (ω t)³/6: after one step it is ~2.6e-6 of the step
    assert vel[k0 + 1] < 1e-4
    # and after 1 s (ω t = 10) it is within 1 - e^-10 (1 + 10 + 50) ≈ 0.3 % of the step
    assert vel[k0 + round(1.0 / DT)] == pytest.approx(3.0, rel=3e-3)


# ---------------------------------------------------------------- time grid


def test_time_going_backwards_is_refused() -> None:
    """Given a model asked for t = 1 s, then asking for an earlier time raises ValueError,
    while asking again for 1 s gives the same sample."""
    model = GustModel(resolve_gust_profile("S1_light"), DT, np.random.default_rng(1))
    sample = model.wind_at(1.0, ORIGIN)
    assert model.wind_at(1.0, ORIGIN) is sample
    with pytest.raises(ValueError, match="time went backwards"):
        model.wind_at(1.0 - DT, ORIGIN)


@pytest.mark.parametrize("t_s", [0.5 * DT, 1.0 + 0.01 * DT, math.nan, math.inf, -DT])
def test_times_off_the_grid_are_refused(t_s: float) -> None:
    """Given a time off the 400 Hz grid by more than dt/1000 (or not finite, or before 0), then
    wind_at raises ValueError."""
    model = GustModel(resolve_gust_profile("S1_light"), DT, np.random.default_rng(1))
    with pytest.raises(ValueError):
        model.wind_at(t_s, ORIGIN)


def test_float_noise_in_the_time_is_accepted() -> None:
    """Given times accumulated by repeated addition (t += dt), then they count as grid steps."""
    model = GustModel(resolve_gust_profile("S1_light"), DT, np.random.default_rng(1))
    reference = GustModel(resolve_gust_profile("S1_light"), DT, np.random.default_rng(1))
    t = 0.0
    for k in range(4000):
        assert model.wind_at(t, ORIGIN) == reference.wind_at(k * DT, ORIGIN)
        t += DT
