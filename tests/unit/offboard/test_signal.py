"""The proof of life and the loss fallback (fcu.offboard.signal; offboard.md §2.1, §2.6)."""

from __future__ import annotations

import pytest

from fcu.mission.flight_modes import FlightMode
from fcu.offboard.signal import REPORT_PERIOD_S, OffboardSignal, fallback_mode


def test_one_valid_setpoint_makes_the_signal_available_for_com_of_loss_t():
    """Given one valid setpoint at t = 10 s and COM_OF_LOSS_T 1 s, then available until
    11 s (exclusive) and not after; nothing before the first setpoint."""
    signal = OffboardSignal()
    assert not signal.available(10.0, 1.0)
    signal.accept(10.0)
    assert signal.available(10.999, 1.0)
    assert not signal.available(11.0, 1.0)
    assert signal.age_s(11.5) == pytest.approx(1.5)


def test_refusals_are_all_counted_and_reported_at_most_once_a_second_per_kind():
    signal = OffboardSignal()
    reports = [signal.refuse("force", 0.05 * k) for k in range(40)]  # 20 Hz for 2 s
    assert signal.refused["force"] == 40
    assert sum(reports) == 2  # at 0 s and at 1 s
    assert signal.refuse("frame", 0.06)  # another kind is reported on its own
    assert signal.accepted == 0 and signal.last_valid_s is None  # no proof of life
    assert REPORT_PERIOD_S == 1.0


@pytest.mark.parametrize(
    ("obl", "rcl", "mode"),
    [
        (0, 2, FlightMode.RTL),  # the defaults: Position, no manual control -> Return
        (1, 1, FlightMode.HOLD),  # Altitude -> NAV_RCL_ACT Hold
        (2, 3, FlightMode.LAND),  # Stabilized -> NAV_RCL_ACT Land
        (3, 1, FlightMode.RTL),
        (4, 2, FlightMode.LAND),
        (5, 2, FlightMode.HOLD),
        (9, 9, FlightMode.RTL),  # unknown values: Return
    ],
)
def test_fallback_follows_com_obl_rc_act_then_nav_rcl_act(obl, rcl, mode):
    assert fallback_mode(obl, rcl) is mode
