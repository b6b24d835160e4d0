"""The tracking figures of a flight, accumulated step by step (pure: floats in, figures out).

One place computes them, so the in-process runner (:func:`sitl.simulation.simulate`) and the
figures rebuilt from a log (:mod:`logs.flight_report`) cannot drift apart: both feed the same
accumulator with the same values in the same order and get bit-identical figures.

Per step the caller gives, in this order:

1. :meth:`TrackingAccumulator.add_error` with the true position and the reference position
   at the same instant; it answers False when the flight is lost (error of at least
   :data:`DIVERGENCE_ERROR_M`, or NaN), after which the caller stops feeding steps;
2. :meth:`TrackingAccumulator.add_disturbance` with the controller's disturbance estimate and
   the disturbance actually applied (only for controllers that estimate one);
3. :meth:`TrackingAccumulator.add_controls` with the step's saturation flag and its cyclic
   virtual controls (u2, u3).

The per-step cost is a few float operations on plain Python floats (no numpy): the runner
steps 10^4-10^5 times per flight and is benchmarked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

DIVERGENCE_ERROR_M = 50.0  # a tracking error this large means the flight is lost


@dataclass(frozen=True, slots=True)
class TrackingFigures:
    """The tracking figures of one flight, named as the report keys.

    ``max_error_m`` is infinite for a diverged flight; the disturbance figures are None when
    the controller estimates no disturbance (``_z`` also when the true vertical disturbance
    was zero throughout). ``steps`` counts every step whose error was measured, the diverging
    one included; ``actuator_activity_rad_s2`` is the mean of |delta u2| / 2 + |delta u3| / 2
    between consecutive steps.
    """

    rmse_m: float
    rmse_xy_m: float
    rmse_z_m: float
    max_error_m: float
    disturbance_estimate_rel_rmse: float | None
    disturbance_estimate_rel_rmse_z: float | None
    steps: int
    diverged: bool
    saturated_steps: int
    actuator_activity_rad_s2: float


class TrackingAccumulator:
    """Running sums of one flight's tracking figures; :meth:`figures` reads them out."""

    __slots__ = (
        "_activity",
        "_diverged",
        "_last_u2",
        "_last_u3",
        "_max_err",
        "_saturated",
        "_sq_dist_err_xy",
        "_sq_dist_err_z",
        "_sq_dist_xy",
        "_sq_dist_z",
        "_sq_xy",
        "_sq_z",
        "_steps",
    )

    def __init__(self) -> None:
        self._sq_xy = 0.0
        self._sq_z = 0.0
        self._max_err = 0.0
        self._sq_dist_err_xy = 0.0
        self._sq_dist_xy = 0.0
        self._sq_dist_err_z = 0.0
        self._sq_dist_z = 0.0
        self._saturated = 0
        self._activity = 0.0
        self._last_u2: float | None = None
        self._last_u3 = 0.0
        self._steps = 0
        self._diverged = False

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def diverged(self) -> bool:
        return self._diverged

    def add_error(self, pos_enu_m: Sequence[float], ref_pos_enu_m: Sequence[float]) -> bool:
        """Count one step's tracking error (true minus reference position, ENU, m).

        Returns False when the error shows the flight lost (at least
        :data:`DIVERGENCE_ERROR_M`, or NaN): the maximum becomes infinite and the caller
        should feed no further steps. The diverging step still counts in the RMSE sums.
        """
        ex = pos_enu_m[0] - ref_pos_enu_m[0]
        ey = pos_enu_m[1] - ref_pos_enu_m[1]
        ez = pos_enu_m[2] - ref_pos_enu_m[2]
        e_xy2 = ex * ex + ey * ey
        self._sq_xy += e_xy2
        self._sq_z += ez * ez
        self._steps += 1
        err = math.sqrt(e_xy2 + ez * ez)
        if not err < DIVERGENCE_ERROR_M:  # also catches NaN
            self._diverged = True
            self._max_err = math.inf
            return False
        self._max_err = max(self._max_err, err)
        return True

    def add_disturbance(
        self, estimate_enu_mps2: Sequence[float], true_enu_mps2: Sequence[float]
    ) -> None:
        """Count one step's disturbance estimate against the disturbance applied (m/s²)."""
        w_hat = estimate_enu_mps2
        w = true_enu_mps2
        # ``** 2`` and not ``x * x``: the runner's figures were computed so, and must stay
        # bit-identical (pow and multiplication may round differently in the last bit)
        # a float's ``** 2`` raises OverflowError where ``x * x`` gives inf: an estimate that
        # ran away (an observer driven unstable) is an infinite error, not a crash
        try:
            self._sq_dist_err_xy += (w_hat[0] - w[0]) ** 2 + (w_hat[1] - w[1]) ** 2
        except OverflowError:
            self._sq_dist_err_xy = math.inf
        self._sq_dist_xy += w[0] * w[0] + w[1] * w[1]
        try:
            self._sq_dist_err_z += (w_hat[2] - w[2]) ** 2
        except OverflowError:
            self._sq_dist_err_z = math.inf
        self._sq_dist_z += w[2] * w[2]

    def add_controls(self, saturated: bool, u2_rad_s2: float, u3_rad_s2: float) -> None:
        """Count one step's saturation flag (any output clipped) and cyclic virtual controls."""
        if saturated:
            self._saturated += 1
        last_u2 = self._last_u2
        if last_u2 is not None:
            self._activity += 0.5 * (abs(u2_rad_s2 - last_u2) + abs(u3_rad_s2 - self._last_u3))
        self._last_u2 = u2_rad_s2
        self._last_u3 = u3_rad_s2

    def figures(self) -> TrackingFigures:
        """The figures of the steps counted so far (zeros, not NaN, before the first step)."""
        steps = self._steps
        n = max(steps, 1)
        sq_xy, sq_z = self._sq_xy, self._sq_z
        sq_dist_xy, sq_dist_z = self._sq_dist_xy, self._sq_dist_z
        has_observer = sq_dist_xy > 0.0
        return TrackingFigures(
            rmse_m=math.sqrt((sq_xy + sq_z) / n),
            rmse_xy_m=math.sqrt(sq_xy / n),
            rmse_z_m=math.sqrt(sq_z / n),
            max_error_m=self._max_err,
            disturbance_estimate_rel_rmse=(
                math.sqrt(self._sq_dist_err_xy / sq_dist_xy) if has_observer else None
            ),
            disturbance_estimate_rel_rmse_z=(
                math.sqrt(self._sq_dist_err_z / sq_dist_z)
                if has_observer and sq_dist_z > 0
                else None
            ),
            steps=steps,
            diverged=self._diverged,
            saturated_steps=self._saturated,
            actuator_activity_rad_s2=self._activity / max(steps - 1, 1),
        )
