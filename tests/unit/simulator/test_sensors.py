"""The simulator's rangefinder, visual odometry and IMU bias: known answers and statistics.

Given/when/then with fixed seeds; every tolerance is derived from the noise the settings state
(the standard error of a sample mean or variance), so a test fails on a wrong model, not on an
unlucky draw.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim_bridge.common.params import with_params
from sim_bridge.common.state import VehicleState
from sim_bridge.environment.gust_profile import GustProfile
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sensors.imu import Imu, ImuBias
from sim_bridge.sensors.rangefinder import (
    SIGNAL_QUALITY_INVALID,
    SIGNAL_QUALITY_PERFECT,
    Rangefinder,
    RangefinderParams,
    slant_range_m,
)
from sim_bridge.sensors.texture_profile import (
    TextureProfile,
    TextureProfileError,
    TextureRegion,
    parse_texture_profile,
    resolve_texture_profile,
)
from sim_bridge.sensors.vio import Vio, VioParams
from sim_bridge.sim_core import SimCore, vio_params
from sim_bridge.sim_params import SimParams

DT_S = 1.0 / 400.0
USEC = 2500  # one 400 Hz step
LIFT = ActuatorCommands(0.9, 0.9, 0.0, 0.0)  # climbs past 1 m in about 1.4 s


def hover(
    height_m: float, roll: float = 0.0, pitch: float = 0.0, east_m: float = 0.0
) -> VehicleState:
    return VehicleState(
        0.0, (east_m, 0.0, height_m), (0.0, 0.0, 0.0), (roll, pitch, 0.3), (0.0,) * 3
    )


def run_sensor(sensor, states, *, noisy=True):
    """(arrival step, sample) of every sample a sensor delivers over ``states``, one a step."""
    out = []
    for k, state in enumerate(states):
        sample = sensor.measure(k, k, k * USEC, state, noisy=noisy)
        if sample is not None:
            out.append((k, sample))
    return out


# ---- rangefinder ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("height", "roll", "pitch", "want"),
    [
        (10.0, 0.0, 0.0, 10.0),
        (10.0, math.radians(60), 0.0, 20.0),  # 1 / cos 60 deg = 2
        (3.0, math.radians(30), math.radians(30), 4.0),  # cos^2 30 deg = 3/4
        (5.0, math.radians(91), 0.0, None),  # beam above the horizon
    ],
)
def test_slant_range_follows_the_tilt(height, roll, pitch, want) -> None:
    got = slant_range_m(height, roll, pitch)
    assert got == pytest.approx(want) if want is not None else got is None


def test_rangefinder_rate_latency_and_stamp_on_the_step_grid() -> None:
    """Given 50 Hz and 5 ms on a 400 Hz grid, when stepped 1 s, then a sample every 8th step,
    arriving 2 steps after its capture, stamped with the capture time."""
    rf = Rangefinder(RangefinderParams(), DT_S, np.random.default_rng(0), ground_alt_m=0.0)
    got = run_sensor(rf, [hover(5.0)] * 400)
    assert len(got) == 50
    assert [k for k, _ in got] == [8 * j + 2 for j in range(50)]
    assert all(s.time_usec == (k - 2) * USEC for k, s in got)


def test_rangefinder_noise_has_the_stated_std() -> None:
    """2000 samples at 5 m: mean within 4 standard errors (sigma / sqrt(n) = 0.56 mm), std
    within 4 standard errors of a std (sigma / sqrt(2n) = 0.4 mm) of 2.5 cm."""
    rf = Rangefinder(RangefinderParams(), DT_S, np.random.default_rng(1), ground_alt_m=0.0)
    d = np.array([s.distance_m for _, s in run_sensor(rf, [hover(5.0)] * 16_000)])
    n, sigma = len(d), 0.025
    assert n == 2000
    assert abs(d.mean() - 5.0) < 4 * sigma / math.sqrt(n)
    assert abs(d.std() - sigma) < 4 * sigma / math.sqrt(2 * n)
    assert rf.params.noise_m**2 == pytest.approx(0.025**2)


@pytest.mark.parametrize(
    ("state", "valid"),
    [
        (hover(39.0), True),
        (hover(41.0), False),  # beyond the 40 m range
        (hover(30.0, roll=math.radians(45)), False),  # 42.4 m along the tilted beam
        (hover(0.01), False),  # below the 5 cm minimum
    ],
)
def test_rangefinder_range_limits(state, valid) -> None:
    rf = Rangefinder(RangefinderParams(noise_m=0.0), DT_S, None, ground_alt_m=0.0)
    (_, sample), *_ = run_sensor(rf, [state] * 3)
    assert (sample.distance_m is not None) == valid
    assert sample.signal_quality == (SIGNAL_QUALITY_PERFECT if valid else SIGNAL_QUALITY_INVALID)


# ---- visual odometry -----------------------------------------------------------------------


def test_vio_rate_latency_and_capture_time() -> None:
    """30 Hz on 400 Hz: 30 fixes a second; 50 ms = 20 steps after capture, stamped with it."""
    vio = Vio(
        VioParams(),
        DT_S,
        np.random.default_rng(2),
        None,
        texture=TextureProfile(),
        ground_alt_m=0.0,
    )
    got = run_sensor(vio, [hover(5.0)] * 420)
    assert len([k for k, _ in got if k < 400 + 20]) == 30
    assert all(k - s.time_usec // USEC == 20 for k, s in got)
    assert got[0][0] == 20


def test_vio_no_fix_below_the_minimum_height() -> None:
    vio = Vio(
        VioParams(latency_s=0.0),
        DT_S,
        np.random.default_rng(2),
        None,
        texture=TextureProfile(),
        ground_alt_m=0.0,
    )
    assert run_sensor(vio, [hover(0.99)] * 400) == []
    assert vio.frames == 30 and vio.fixes == 0


def test_vio_white_noise_and_heading_walk_have_their_stated_sizes() -> None:
    """White noise only: position std 2 cm within 4 standard errors of a std over 3000 fixes;
    heading walk only: the heading error's variance grows as q^2 t (std of the final error over
    200 runs within 20 %: the relative standard error of a std over 200 is 5 %)."""
    white = VioParams(latency_s=0.0, vel_sigma_mps=0.0, pos_walk=0.0, yaw_walk=0.0)
    vio = Vio(
        white, DT_S, np.random.default_rng(3), None, texture=TextureProfile(), ground_alt_m=0.0
    )
    x = np.array([s.pos_enu_m[0] for _, s in run_sensor(vio, [hover(5.0)] * 40_000)])
    assert abs(x.std() - 0.02) < 4 * 0.02 / math.sqrt(2 * len(x))
    q = 0.01  # rad/sqrt(s): large, so the test reads it clearly
    walk = VioParams(latency_s=0.0, pos_sigma_m=0.0, vel_sigma_mps=0.0, pos_walk=0.0, yaw_walk=q)
    finals = []
    for seed in range(200):
        v = Vio(
            walk,
            DT_S,
            np.random.default_rng(seed),
            None,
            texture=TextureProfile(),
            ground_alt_m=0.0,
        )
        fixes = run_sensor(v, [hover(5.0)] * 1601)  # 4 s
        finals.append(fixes[-1][1].euler_rad[2] - 0.3)
    t_s = 4.0
    assert np.std(finals) == pytest.approx(q * math.sqrt(t_s), rel=0.2)
    assert fixes[-1][1].yaw_variance_rad2 == pytest.approx(q**2 * t_s, rel=0.01)


def test_vio_drops_fixes_over_featureless_ground_and_counts_the_reset() -> None:
    """A featureless strip 20-30 m east: no fix over it, quality 50 over a half-textured one,
    and the counter says the odometry restarted after it."""
    texture = TextureProfile(
        "strip",
        (
            TextureRegion((20.0, 30.0), (-5.0, 5.0), 0.0),
            TextureRegion((40.0, 50.0), (-5.0, 5.0), 0.5),
        ),
    )
    params = VioParams(latency_s=0.0)
    vio = Vio(
        params,
        DT_S,
        np.random.default_rng(4),
        np.random.default_rng(5),
        texture=texture,
        ground_alt_m=0.0,
    )
    states = [hover(5.0, east_m=0.025 * k) for k in range(2400)]  # 10 m/s east, 6 s
    got = [(states[k].pos_enu_m[0], s) for k, s in run_sensor(vio, states)]
    assert not any(20.0 < e < 30.0 for e, _ in got)
    assert {s.quality for e, s in got if e < 20.0} == {100}
    half = [s for e, s in got if 40.0 < e < 50.0]
    assert half and {s.quality for s in half} == {50}
    # 1 s over the half texture = 30 frames, each kept with probability 1/2: well inside 5..25
    assert 5 < len(half) < 25
    assert got[-1][1].reset_counter >= 1
    assert {s.reset_counter for e, s in got if e < 20.0} == {0}


def _vio_run(params: VioParams, steps: int = 800, seed: int = 8) -> tuple[Vio, list]:
    """(the odometry, its (arrival step, fix) list) hovering at 5 m for ``steps`` steps,
    no latency: a fix's capture time is its arrival step's time."""
    vio = Vio(
        params,
        DT_S,
        np.random.default_rng(seed),
        None,
        texture=TextureProfile(),
        ground_alt_m=0.0,
    )
    return vio, run_sensor(vio, [hover(5.0)] * steps)


def test_vio_flight_6_slip_loses_one_frame_then_stamps_each_fix_one_frame_early() -> None:
    """Given SIM_VIO_SLIP_T = 1 s: the first frame at or after 1 s of flight gives no fix and
    no base reset; every later fix is stamped with the capture time of the frame before it;
    the fixes themselves (their draws) are those of the flight without the slip."""
    base = VioParams(latency_s=0.0)
    _, clean = _vio_run(base)
    vio, slipped = _vio_run(replace(base, slip_t_s=1.0))
    captures = [k * USEC for k, _ in clean]  # latency 0: arrival step = capture step
    lost = next(i for i, c in enumerate(captures) if c * 1e-6 >= 1.0)
    assert vio.slip_usec == captures[lost]
    assert len(slipped) == len(clean) - 1
    assert [k for k, _ in slipped] == [k for i, (k, _) in enumerate(clean) if i != lost]
    for i, (_, fix) in enumerate(slipped):
        j = i if i < lost else i + 1  # the clean fix of the same frame
        want_stamp = captures[j] if j < lost else captures[j - 1]
        assert fix.time_usec == want_stamp, (i, fix.time_usec, want_stamp)
        assert fix.pos_enu_m == clean[j][1].pos_enu_m  # same frame, same draws
        assert fix.reset_counter == 0
    # one frame period early: 30 Hz on the 400 Hz grid is 13 or 14 steps
    early = {captures[j] - captures[j - 1] for j in range(lost + 1, len(captures))}
    assert early <= {13 * USEC, 14 * USEC}, early


def test_vio_flight_53_desync_offsets_the_stamps_by_a_step_and_a_growing_drift() -> None:
    """Given SIM_VIO_DSYNC_T = 0.5 s, SIM_VIO_DSYNC_MS = 200, SIM_VIO_DSYNC_RT = 100 ms/s:
    stamps before 0.5 s are the capture times; after it, capture + 200 ms + 100 ms/s of
    flight since 0.5 s, so the offset has grown by 150 ms at 2 s."""
    base = VioParams(latency_s=0.0)
    _, clean = _vio_run(base)
    _, late = _vio_run(replace(base, desync_t_s=0.5, desync_ms=200.0, desync_rate_ms_per_s=100.0))
    assert len(late) == len(clean)
    for (k, fix), (_, ref) in zip(late, clean):
        t_s = k * DT_S
        want_ms = 0.0 if t_s < 0.5 else 200.0 + 100.0 * (t_s - 0.5)
        assert fix.time_usec - ref.time_usec == round(want_ms * 1e3), (k, fix.time_usec)
        assert fix.pos_enu_m == ref.pos_enu_m
    last_offset_ms = (late[-1][1].time_usec - clean[-1][1].time_usec) * 1e-3
    assert last_offset_ms == pytest.approx(200.0 + 100.0 * (late[-1][0] * DT_S - 0.5))
    # a large negative step never stamps before the epoch
    _, early = _vio_run(replace(base, desync_t_s=0.1, desync_ms=-1000.0), steps=200)
    assert min(f.time_usec for _, f in early) >= 0


def test_vio_timing_knobs_are_simulator_parameters() -> None:
    """The SIM_VIO_SLIP_T / SIM_VIO_DSYNC_* rows reach the odometry, off by default."""
    assert vio_params(SimParams()) == VioParams()
    sim = with_params(
        SimParams(),
        {
            "SIM_VIO_SLIP_T": 20.0,
            "SIM_VIO_DSYNC_T": 30.0,
            "SIM_VIO_DSYNC_MS": 150.0,
            "SIM_VIO_DSYNC_RT": -5.0,
        },
    )
    got = vio_params(sim)
    assert (got.slip_t_s, got.desync_t_s, got.desync_ms, got.desync_rate_ms_per_s) == (
        20.0,
        30.0,
        150.0,
        -5.0,
    )


def test_texture_profiles_parse_and_refuse() -> None:
    profile = resolve_texture_profile("sand_strip")
    assert profile.texture_at(45.0, 0.0) == 0.0 and profile.texture_at(0.0, 0.0) == 1.0
    assert resolve_texture_profile("uniform") == TextureProfile()
    for bad in (
        '{"regions": [{"east_m": [2, 1], "north_m": [0, 1], "texture": 0}]}',
        '{"regions": [{"east_m": [0, 1], "north_m": [0, 1], "texture": 2}]}',
        '{"regions": [{"east_m": [0, 1], "north_m": [0, 1]}]}',
        '{"name": "a", "name": "b"}',
    ):
        with pytest.raises(TextureProfileError):
            parse_texture_profile(bad)


# ---- IMU bias --------------------------------------------------------------------------------


def test_imu_bias_is_off_and_draws_nothing_at_zero() -> None:
    rng = np.random.default_rng(6)
    before = rng.bit_generator.state
    bias = ImuBias(SimParams(), DT_S, rng)
    assert not bias.active and rng.bit_generator.state == before


def test_imu_bias_offset_and_walk_have_their_stated_sizes() -> None:
    """Offset std 0.4 m/s^2 over 300 IMUs x 3 axes within 4 standard errors of a std; the walk
    over 1 s (400 steps) of 0.01 m/s^2/sqrt(s): std of the change within 4 standard errors."""
    sim = with_params(SimParams(), {"SIM_ACC_BIAS": 0.4, "SIM_ACC_BRW": 0.01})
    offsets, changes = [], []
    for seed in range(300):
        bias = ImuBias(sim, DT_S, np.random.default_rng(seed))
        b0 = bias.offset
        for _ in range(400):
            bias.next(noisy=True)
        offsets.extend(b0[:3])
        changes.extend(b - a for a, b in zip(b0[:3], bias.offset[:3], strict=True))
        assert bias.offset[3:] == (0.0, 0.0, 0.0)  # gyro settings are 0
    n = len(offsets)
    assert abs(np.std(offsets) - 0.4) < 4 * 0.4 / math.sqrt(2 * n)
    assert abs(np.std(changes) - 0.01) < 4 * 0.01 / math.sqrt(2 * n)


def test_imu_bias_adds_to_the_samples_and_walks_only_in_flight() -> None:
    sim = with_params(
        SimParams(),
        {"SIM_ACC_RND": 0.0, "SIM_GYR_RND": 0.0, "SIM_GYR_BIAS": 0.05, "SIM_GYR_BRW": 0.001},
    )
    bias = ImuBias(sim, DT_S, np.random.default_rng(7))
    imu = Imu(sim, None, gravity_mps2=3.711, bias=bias)
    offset = bias.offset
    state = hover(0.0)
    pad = [imu.measure(state, (0.0, 0.0, 0.0), 0, noisy=False) for _ in range(5)]
    assert all(s.gyro_frd_rad_s == offset[3:] for s in pad) and bias.offset == offset
    imu.measure(state, (0.0, 0.0, 0.0), 0, noisy=True)
    assert bias.offset != offset


# ---- the simulator: same seed, same samples, whatever the pad time -------------------------


def flight_sensors(pad_steps: int, sim: SimParams, flight_steps: int = 1200):
    """The rangefinder, VIO and IMU samples of the flight after ``pad_steps`` on the pad, with
    their time since lift-off instead of the absolute stamp."""
    core = SimCore(VehicleParams(), sim, GustProfile(), 400.0, np.random.default_rng(8))
    for _ in range(pad_steps):
        core.observe()
        core.advance(ActuatorCommands.idle())
    lift_usec = core.time_usec(core.step)
    out = []
    for _ in range(flight_steps):
        obs = core.observe()
        for kind, sample in (("range", obs.range), ("vio", obs.vio)):
            if sample is not None and sample.time_usec > lift_usec:
                out.append((kind, obs.time_usec - lift_usec, replace(sample, time_usec=0)))
        out.append(("imu", obs.imu.accel_frd_mps2, obs.imu.gyro_frd_rad_s))
        core.advance(LIFT)
    return out


def test_same_seed_same_sensor_samples_whatever_the_pad_time() -> None:
    sim = with_params(SimParams(), {"SIM_ACC_BIAS": 0.1, "SIM_ACC_BRW": 0.001, "SIM_GYR_BRW": 1e-4})
    short, long = flight_sensors(3, sim), flight_sensors(251, sim)
    assert short == long
    kinds = {row[0] for row in short}
    assert kinds == {"range", "vio", "imu"}


def test_default_imu_samples_do_not_change_with_the_new_sensors() -> None:
    """The IMU stream of the default settings is the one of the generators before the bias,
    rangefinder and VIO existed: the third child of spawn(3) feeds it."""
    core = SimCore(VehicleParams(), SimParams(), GustProfile(), 400.0, np.random.default_rng(9))
    old = Imu(
        SimParams(), np.random.default_rng(9).spawn(3)[2], gravity_mps2=VehicleParams().gravity_mps2
    )
    core.observe()
    core.advance(LIFT)
    for _ in range(50):
        obs = core.observe()
        want = old.measure(obs.truth, obs.acc_enu_mps2, obs.time_usec, noisy=True)
        assert obs.imu == want
        core.advance(LIFT)
