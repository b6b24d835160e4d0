"""A fix stamped after it arrived: a camera clock that left the IMU's (Ingenuity's flight 53).

Given an aligned estimator, a capture-stamped fix whose stamp is later than the IMU's newest
sample by more than one filter period (EKF2_PREDICT_US, 10 ms) is refused and counted as from
the future, and a run of them spanning EKF2_EV_REJ_T is "vision rejected"; a fix stamped
within the filter period is kept (the same instant to the filter).
"""

from __future__ import annotations

from test_estimator_inputs import DT_USEC, Vis, aligned_estimator, still

from fcu.estimation.ekf_params import EkfParams


def test_a_fix_stamped_after_its_arrival_is_refused_and_counted() -> None:
    est = aligned_estimator()
    now = 599 * DT_USEC  # the newest IMU sample
    assert not est.push_vision(Vis(now + 100_000))
    assert est.counts.vision.rejected_future == 1
    assert est.counts.vision.total_rejected() == 1
    assert est.push_vision(Vis(now + 5_000))  # within one 10 ms filter period: kept
    assert est.counts.vision.rejected_future == 1


def test_a_run_of_future_fixes_is_vision_rejected() -> None:
    est = aligned_estimator()
    reject_usec = round(EkfParams().vision_reject_s * 1e6)
    k = 600
    first = k * DT_USEC
    # a 30 Hz camera whose stamps run 150 ms ahead of the IMU, for EKF2_EV_REJ_T and two frames
    while k * DT_USEC - first <= reject_usec + 80_000:
        est.push_imu(still(k))
        if k % 13 == 0:
            est.push_vision(Vis(k * DT_USEC + 150_000))
        k += 1
    status = est.status(k * DT_USEC)
    assert status.vision_rejected, status
    assert est.counts.vision.fused == 0
    assert est.counts.vision.rejected_future >= 9, est.counts.vision
