"""The report of ``mars-sitl fly``: the keys of ``mars-sitl simulate`` plus the mission's.

The tracking figures come from the flight's MCAP log (:func:`logs.flight_report.flight_figures`):
the simulator's truth against the FCU's own reference at the same step, over the steps the FCU
flew a reference. Over the same steps, ``nav_rmse_m`` (estimate vs truth) and
``control_rmse_m`` (estimate vs reference) split that error at the estimate
(:class:`logs.flight_report.NavFigures`): the estimator's ``/fcu/est/state`` when the log has
it, else the nav solution the controller flew on (the loop records' measurement, on the ideal
navigation path the simulator's navigation solution); ``nav_source`` says which
(``estimator``, ``controller_input``), and all three are null when the log holds neither. The
mission figures come from what the ground station saw (:class:`gcs.fly.FlightOutcome`). The
plots are drawn from the same log.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path

from gcs.fly import FlightOutcome
from logs.flight_report import (
    LIFTOFF_WINDOW_S,
    NAV_FROM_CONTROLLER_INPUT,
    NAV_FROM_ESTIMATOR,
    flight_figures,
)
from logs.plot import plot_flight
from logs.reader import LogError, open_log


def fly_report(
    *,
    controller: str,
    seed: int,
    gusts: str,
    rate_hz: float,
    log_path: Path,
    outcome: FlightOutcome,
    wall_time_s: float,
    sim_params: Mapping[str, float] | None = None,
    nav: str = "ekf",
) -> dict[str, object]:
    """The JSON report; figures that cannot be computed (no log) are null.

    ``nav`` is what the controller flew on (``--nav``: ekf or ideal). ``sim_params`` are the
    ``--sim-param`` values the simulator started with (``sim_params``
    of the report: the true plant's model errors, the navigation error ...; empty for none).
    """
    report: dict[str, object] = {"controller": controller, "nav": nav}
    plot_path: Path | None = log_path.with_suffix(".png")
    estimate_plot_path: Path | None = None
    try:
        log = open_log(log_path)
        figures = flight_figures(log)
        estimate_plot_path = plot_flight(log, plot_path).estimate_path
    except LogError as exc:
        report["log_error"] = str(exc)
        figures = None
        plot_path = None
    if figures is not None:
        report.update(dataclasses.asdict(figures.tracking))
        nav = figures.nav
        report["nav_rmse_m"] = None if nav is None else nav.nav_rmse_m
        report["control_rmse_m"] = None if nav is None else nav.control_rmse_m
        report["nav_source"] = None if nav is None else nav.source
        report["nav_steps"] = 0 if nav is None else nav.steps
        report["sim_time_s"] = figures.flown_time_s
        report["liftoff_max_error_m"] = figures.liftoff_max_error_xy_m
    report.update(
        {
            "wall_time_s": wall_time_s,
            "real_time_factor": (
                figures.flown_time_s / wall_time_s
                if figures is not None and wall_time_s > 0
                else None
            ),
            # the FCU's controller runs in another process; its time per step is measured by
            # `mars-sitl simulate` and the benchmark, not by a SITL flight
            "controller_us_per_step": None,
            "seed": seed,
            "gust_profile": gusts,
            "robust": False,
            "rate_hz": rate_hz,
            "sim_params": dict(sim_params or {}),
            "mission_items_total": outcome.mission_items_total,
            "mission_items_reached": outcome.mission_items_reached,
            "landed": outcome.landed,
            "log_path": str(log_path),
            "plot_path": None if plot_path is None else str(plot_path),
            "estimate_plot_path": None if estimate_plot_path is None else str(estimate_plot_path),
        }
    )
    return {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in report.items()
    }


_NAV_WHAT = {
    NAV_FROM_ESTIMATOR: "estimator",
    NAV_FROM_CONTROLLER_INPUT: "nav solution flown",
}


def format_fly_report(report: dict[str, object]) -> str:
    """The report as the operator reads it."""

    def mm(key: str) -> str:
        v = report.get(key)
        return "      n/a" if not isinstance(v, float) else f"{1e3 * v:9.2f} mm"

    def pct(key: str) -> str:
        v = report.get(key)
        return "      n/a" if not isinstance(v, float) else f"{100 * v:9.3f} %"

    reached = f"{report['mission_items_reached']}/{report['mission_items_total']}"
    lines = [
        f"mars-sitl fly: {report['controller']} on gusts '{report['gust_profile']}', "
        f"seed {report['seed']}",
        f"  mission           {reached} items reached, "
        f"{'landed' if report['landed'] else 'NOT LANDED'}",
    ]
    sim_params = report.get("sim_params")
    if isinstance(sim_params, dict) and sim_params:
        shown = ", ".join(f"{name} {value:g}" for name, value in sim_params.items())
        lines.append(f"  simulator         {shown}")
    if "log_error" in report:
        lines.append(f"  no figures: {report['log_error']}")
    else:
        rtf = report.get("real_time_factor")
        nav_what = _NAV_WHAT.get(str(report.get("nav_source")), "no estimate in the log")
        lines += [
            f"  flown             {report['sim_time_s']:9.2f} s at {report['rate_hz']:g} Hz"
            f" ({report['steps']} steps with a reference)",
            f"  RMSE 3D           {mm('rmse_m')}   (truth vs the FCU reference, same step)",
            f"  RMSE xy / z       {mm('rmse_xy_m')} / {mm('rmse_z_m').strip()}",
            f"  RMSE nav          {mm('nav_rmse_m')}   ({nav_what} vs truth)",
            f"  RMSE control      {mm('control_rmse_m')}   ({nav_what} vs the FCU reference)",
            f"  max error         {mm('max_error_m')}",
            f"  lift-off error    {mm('liftoff_max_error_m')}   (horizontal, first"
            f" {LIFTOFF_WINDOW_S:g} s after lift-off)",
            f"  w_xy estimate err {pct('disturbance_estimate_rel_rmse')} of RMS true disturbance",
            f"  w_z estimate err  {pct('disturbance_estimate_rel_rmse_z')}",
            f"  saturated steps   {report['saturated_steps']:9d}",
            f"  wall time         {report['wall_time_s']:9.2f} s"
            + (f" ({rtf:.1f}x real time)" if isinstance(rtf, float) else ""),
        ]
    lines.append(f"  log               {report['log_path']}")
    if report.get("plot_path"):
        lines.append(f"  plot              {report['plot_path']}")
    if report.get("estimate_plot_path"):
        lines.append(f"  estimate plot     {report['estimate_plot_path']}")
    return "\n".join(lines)
