"""The summary of a campaign: per controller the distribution of RMSE and max error, and plots.

Beside the tracking RMSE (truth against the reference) the table splits it at the navigation
the controller flew on: its error against the truth (nav RMSE) and the reference against it
(control RMSE); on the estimator (``"nav": "ekf"``) the first is the estimator's.

Pure figures from the rows (sorted by run id first, so the order in which runs finished does
not matter), then a text table and a PNG of box plots. The table holds no wall-clock figure:
the same campaign seed gives the same table on any machine and any number of workers.
Distributions are over the ``ok`` runs; diverged and failed runs are counted beside them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sitl.sweep.results import RunRow, unique_rows

PERCENTILE = 95.0


@dataclass(frozen=True, slots=True)
class Distribution:
    """Median, 95th percentile and worst of one figure over the ok runs, in m."""

    median_m: float
    p95_m: float
    worst_m: float
    worst_run_id: str


@dataclass(frozen=True, slots=True)
class ControllerSummary:
    controller: str
    runs: int
    ok: int
    diverged: int
    failed: int
    rmse: Distribution | None  # None when no run of this controller was ok
    max_error: Distribution | None
    worst_refly: str
    nav_rmse: Distribution | None = None  # None also when no ok row holds the figure
    control_rmse: Distribution | None = None  # the command that re-flies the run of the worst RMSE


def _distribution(rows: Sequence[RunRow], values: Sequence[float]) -> Distribution:
    worst = int(np.argmax(values))  # the first of equal worsts, in run-id order
    return Distribution(
        median_m=float(np.median(values)),
        p95_m=float(np.percentile(values, PERCENTILE)),
        worst_m=float(values[worst]),
        worst_run_id=rows[worst].run_id,
    )


def summarize(rows: Sequence[RunRow], controllers: Sequence[str]) -> list[ControllerSummary]:
    """One summary per controller, in the campaign's controller order."""
    every = unique_rows(list(rows))
    out = []
    for controller in controllers:
        mine = [r for r in every if r.controller == controller]
        ok = [r for r in mine if r.status == "ok" and None not in (r.rmse_m, r.max_error_m)]
        rmse = _distribution(ok, [r.rmse_m for r in ok]) if ok else None  # type: ignore[misc]
        max_err = _distribution(ok, [r.max_error_m for r in ok]) if ok else None  # type: ignore[misc]
        worst = next((r for r in ok if rmse is not None and r.run_id == rmse.worst_run_id), None)
        split = {
            key: _distribution(have, [getattr(r, key) for r in have]) if have else None
            for key in ("nav_rmse_m", "control_rmse_m")
            for have in [[r for r in ok if getattr(r, key) is not None]]
        }
        out.append(
            ControllerSummary(
                controller=controller,
                runs=len(mine),
                ok=sum(r.status == "ok" for r in mine),
                diverged=sum(r.status == "diverged" for r in mine),
                failed=sum(r.status == "failed" for r in mine),
                rmse=rmse,
                max_error=max_err,
                worst_refly="" if worst is None else worst.refly,
                nav_rmse=split["nav_rmse_m"],
                control_rmse=split["control_rmse_m"],
            )
        )
    return out


def _mm(d: Distribution | None) -> list[str]:
    if d is None:
        return ["n/a", "n/a", "n/a"]
    return [
        f"{1e3 * d.median_m:.1f}",
        f"{1e3 * d.p95_m:.1f}",
        f"{1e3 * d.worst_m:.1f} ({d.worst_run_id})",
    ]


def format_summary(title: str, summaries: Sequence[ControllerSummary]) -> str:
    """The Markdown table of the summaries and the re-fly command of each worst run."""
    header = [
        "controller",
        "runs",
        "ok",
        "diverged",
        "failed",
        "RMSE median mm",
        "RMSE p95 mm",
        "RMSE worst mm (run)",
        "max err median mm",
        "max err p95 mm",
        "max err worst mm (run)",
        "nav RMSE median mm",
        "nav RMSE p95 mm",
        "control RMSE median mm",
        "control RMSE p95 mm",
    ]
    body = [
        [
            s.controller,
            str(s.runs),
            str(s.ok),
            str(s.diverged),
            str(s.failed),
            *_mm(s.rmse),
            *_mm(s.max_error),
            *_mm(s.nav_rmse)[:2],
            *_mm(s.control_rmse)[:2],
        ]
        for s in summaries
    ]
    widths = [max(len(row[i]) for row in [header, *body]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"

    lines = [title, "", line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += [line(row) for row in body]
    lines += ["", "Re-fly the worst-RMSE run of each controller:"]
    lines += [f"  {s.controller:10s} {s.worst_refly or 'n/a (no ok run)'}" for s in summaries]
    return "\n".join(lines)


def plot_summary(rows: Sequence[RunRow], controllers: Sequence[str], path: Path) -> Path:
    """Box plots of RMSE and max error per controller (ok runs) as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    every = unique_rows(list(rows))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    for ax, key, label in (
        (axes[0], "rmse_m", "RMSE 3D [mm]"),
        (axes[1], "max_error_m", "max error [mm]"),
    ):
        data = [
            [
                1e3 * getattr(r, key)
                for r in every
                if r.controller == c and r.status == "ok" and getattr(r, key) is not None
            ]
            for c in controllers
        ]
        ax.boxplot([d if d else [np.nan] for d in data], whis=(5, 95))
        ax.set_xticks(range(1, len(controllers) + 1), list(controllers))
        if any(v > 0.0 for d in data for v in d):
            ax.set_yscale("log")  # controllers differ by orders of magnitude (PID vs FESO)
            # plain tick labels: the default 10^n labels need mathtext fonts
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
        ax.set_ylabel(label)
        ax.set_title(f"{label.split(' [')[0]} per controller (whiskers 5-95 %)")
        ax.grid(True, axis="y", alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
