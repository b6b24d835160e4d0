"""The flat controllers' profile for flying on the FCU's estimator (``--nav ekf``).

Given the defaults, when the profile is taken, then only the aided observers' kinematic
filter changes: it follows the estimate at 100 rad/s, a 1 - exp(-100 x 2.5 ms) = 22 % step
per 400 Hz sample (a 10 ms lag), where FLT_POS_W 2 and FLT_VEL_W 5 rad/s lag it by 0.5 s and
0.2 s. The ideal path's defaults, which the README's figures are flown with, stay as they are.
"""

from __future__ import annotations

import dataclasses
import math

from fcu.control.flat_gains import ESTIMATOR_FUSION_RAD_S, FlatGains, estimator_navigation_gains

RATE_HZ = 400.0


def test_the_profile_changes_only_the_kinematic_filter():
    base = FlatGains()
    profile = estimator_navigation_gains(base)
    changed = {
        f.name
        for f in dataclasses.fields(FlatGains)
        if getattr(profile, f.name) != getattr(base, f.name)
    }
    assert changed == {"fusion_pos_rad_s", "fusion_vel_rad_s"}
    assert profile.fusion_pos_rad_s == profile.fusion_vel_rad_s == ESTIMATOR_FUSION_RAD_S


def test_the_profile_follows_the_estimate_within_a_few_samples():
    step = 1.0 - math.exp(-ESTIMATOR_FUSION_RAD_S / RATE_HZ)
    assert 0.2 < step < 0.25
    # the ideal path's blend takes about 200 samples to follow its fix
    assert 1.0 / FlatGains().fusion_pos_rad_s * RATE_HZ == 200.0


def test_the_ideal_defaults_are_unchanged():
    g = FlatGains()
    assert (g.fusion_pos_rad_s, g.fusion_vel_rad_s, g.fix_delay_s) == (2.0, 5.0, 0.0)
