"""One overview figure of a flight from its log.

Panels: top view of the true path against the reference with the reached waypoints;
altitude; tracking error; FESO disturbance estimate against the true lumped disturbance;
rotor commands; cyclic commands. Each panel draws what the log has and says "no data"
otherwise, so a partial or recovered log still plots.

Topics read (JSON): ``/sim/truth/state`` (``pos_enu_m``, ``rotor_commands`` = upper, lower,
cyclic roll, cyclic pitch after saturation, ``disturbance_acc_enu_mps2``), ``/fcu/ctrl/ref``
(``pos_enu_m``, ``yaw_rad``), ``/fcu/feso/<x|y|z>`` (``disturbance_mps2``) and ``/fcu/events``
(``kind == "item_reached"`` with ``seq`` and ``pos_enu_m``).

When the log has the estimator's ``/fcu/est/state`` (``pos_enu_m``, ``pos_std_enu_m``), a
second figure beside the overview (``<name>_estimate.png``): per axis, the estimate against
the truth with the estimate's ±2σ band, and the estimate's error (estimate - truth,
the truth interpolated to the estimate's instants) with the same band around zero and the
share of the samples inside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from logs.reader import LogError, LogFile, decode_json
from logs.topics import (
    TOPIC_CTRL_PREFIX,
    TOPIC_EST_STATE,
    TOPIC_EVENTS,
    TOPIC_FESO_PREFIX,
    TOPIC_TRUTH,
    sim_time_s,
)

TOPIC_REF = TOPIC_CTRL_PREFIX + "ref"
FESO_AXES = ("x", "y", "z")
FESO_TOPICS = {axis: TOPIC_FESO_PREFIX + axis for axis in FESO_AXES}
PLOT_TOPICS = (TOPIC_TRUTH, TOPIC_REF, TOPIC_EVENTS, *FESO_TOPICS.values(), TOPIC_EST_STATE)
PANELS = ("top view", "altitude", "tracking error", "disturbance", "rotor commands", "cyclic")
AXIS_COLOURS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}
ENU_AXES = ("east", "north", "up")
BAND_SIGMAS = 2.0  # the band drawn around the estimate: ±2σ holds 95 % of a consistent error


@dataclass
class _Series:
    """Samples of one signal: times in simulated seconds and rows of values."""

    t_s: list[float] = field(default_factory=list)
    rows: list[Sequence[float]] = field(default_factory=list)

    def add(self, t_s: float, value: Any, width: int) -> None:
        """One sample; a value left out of its message (not finite) adds none."""
        if isinstance(value, list) and len(value) == width:
            self.rows.append([np.nan if v is None else float(v) for v in value])
            self.t_s.append(t_s)
        elif width == 1 and isinstance(value, int | float) and not isinstance(value, bool):
            self.rows.append([float(value)])
            self.t_s.append(t_s)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.t_s, dtype=float), np.asarray(self.rows, dtype=float)

    def __bool__(self) -> bool:
        return bool(self.t_s)


@dataclass
class FlightData:
    truth_pos: _Series = field(default_factory=_Series)
    truth_rotor: _Series = field(default_factory=_Series)
    truth_dist: _Series = field(default_factory=_Series)
    ref_pos: _Series = field(default_factory=_Series)
    feso: dict[str, _Series] = field(default_factory=lambda: {a: _Series() for a in FESO_AXES})
    waypoints: list[tuple[int, tuple[float, float, float]]] = field(default_factory=list)
    est_pos: _Series = field(default_factory=_Series)
    est_pos_std: _Series = field(default_factory=_Series)


def load_flight(log: LogFile) -> FlightData:
    """The plotted signals; :class:`LogError` when the log has none of the plotted topics."""
    present = [topic for topic in PLOT_TOPICS if topic in log.channels]
    if not present:
        raise LogError(
            f"{log.path.name} has none of the topics a flight plot needs ({', '.join(PLOT_TOPICS)})"
        )
    data = FlightData()
    feso_axis = {topic: axis for axis, topic in FESO_TOPICS.items()}
    for message in log.iter_messages(present):
        obj = decode_json(message.data)
        if not isinstance(obj, dict):
            continue
        t = sim_time_s(message.log_time)
        if message.topic == TOPIC_TRUTH:
            data.truth_pos.add(t, obj.get("pos_enu_m"), 3)
            data.truth_rotor.add(t, obj.get("rotor_commands"), 4)
            data.truth_dist.add(t, obj.get("disturbance_acc_enu_mps2"), 3)
        elif message.topic == TOPIC_REF:
            data.ref_pos.add(t, obj.get("pos_enu_m"), 3)
        elif message.topic == TOPIC_EVENTS:
            pos = obj.get("pos_enu_m")
            if obj.get("kind") == "item_reached" and isinstance(pos, list) and len(pos) == 3:
                data.waypoints.append((int(obj.get("seq", len(data.waypoints))), tuple(pos)))
        elif message.topic in feso_axis:
            data.feso[feso_axis[message.topic]].add(t, obj.get("disturbance_mps2"), 1)
        elif message.topic == TOPIC_EST_STATE:
            pos, std = obj.get("pos_enu_m"), obj.get("pos_std_enu_m")
            if isinstance(pos, list) and isinstance(std, list):  # the band needs both
                data.est_pos.add(t, pos, 3)
                data.est_pos_std.add(t, std, 3)
    return data


def _no_data(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"no data\n({what})", ha="center", va="center", transform=ax.transAxes)
    ax.set_xticks([])
    ax.set_yticks([])


def _top_view(ax, data: FlightData) -> bool:
    ax.set_title("top view (ENU)")
    drawn = False
    if data.ref_pos:
        _, ref = data.ref_pos.arrays()
        ax.plot(ref[:, 0], ref[:, 1], "--", color="black", lw=1.0, label="reference", zorder=3)
        drawn = True
    if data.truth_pos:
        _, pos = data.truth_pos.arrays()
        ax.plot(pos[:, 0], pos[:, 1], color="tab:blue", lw=1.2, label="actual")
        ax.plot(pos[0, 0], pos[0, 1], "o", color="tab:green", ms=6, label="start")
        drawn = True
    if data.waypoints:
        xy = np.asarray([p[:2] for _, p in data.waypoints], dtype=float)
        ax.plot(xy[:, 0], xy[:, 1], "s", color="tab:orange", ms=7, label="waypoint reached")
        for seq, p in data.waypoints:
            ax.annotate(str(seq), (p[0], p[1]), textcoords="offset points", xytext=(5, 5))
        drawn = True
    if not drawn:
        _no_data(ax, f"{TOPIC_TRUTH}, {TOPIC_REF}, {TOPIC_EVENTS}")
        return False
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return True


def _altitude(ax, data: FlightData) -> bool:
    ax.set_title("altitude")
    if not (data.truth_pos or data.ref_pos):
        _no_data(ax, f"{TOPIC_TRUTH}, {TOPIC_REF}")
        return False
    if data.ref_pos:
        t, ref = data.ref_pos.arrays()
        ax.plot(t, ref[:, 2], "--", color="tab:gray", label="reference")
    if data.truth_pos:
        t, pos = data.truth_pos.arrays()
        ax.plot(t, pos[:, 2], color="tab:blue", label="actual")
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("up [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return True


def _tracking_error(ax, data: FlightData) -> bool:
    ax.set_title("tracking error")
    if not (data.truth_pos and data.ref_pos):
        _no_data(ax, f"needs both {TOPIC_TRUTH} and {TOPIC_REF}")
        return False
    t, pos = data.truth_pos.arrays()
    t_ref, ref = data.ref_pos.arrays()
    inside = (t >= t_ref[0]) & (t <= t_ref[-1])
    if not inside.any():
        _no_data(ax, "truth and reference do not overlap in time")
        return False
    t = t[inside]
    pos = pos[inside]
    ref_at = np.column_stack([np.interp(t, t_ref, ref[:, i]) for i in range(3)])
    err = pos - ref_at
    ax.plot(t, np.linalg.norm(err, axis=1), color="black", label="3D")
    ax.plot(t, np.linalg.norm(err[:, :2], axis=1), color="tab:purple", label="horizontal")
    ax.plot(t, np.abs(err[:, 2]), color="tab:cyan", label="vertical")
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("|actual - reference| [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return True


def _disturbance(ax, data: FlightData) -> bool:
    ax.set_title("disturbance: FESO estimate vs truth")
    drawn = False
    if data.truth_dist:
        t, d = data.truth_dist.arrays()
        for i, axis in enumerate(FESO_AXES):
            ax.plot(t, d[:, i], "--", color=AXIS_COLOURS[axis], lw=1, label=f"true d_{axis}")
        drawn = True
    for axis, series in data.feso.items():
        if series:
            t, d = series.arrays()
            ax.plot(t, d[:, 0], color=AXIS_COLOURS[axis], lw=1.2, label=f"estimate d_{axis}")
            drawn = True
    if not drawn:
        _no_data(ax, f"{TOPIC_TRUTH}, {TOPIC_FESO_PREFIX}<axis>")
        return False
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("acceleration [m/s²]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    return True


def _commands(ax, data: FlightData, columns: tuple[int, int], names: tuple[str, str]) -> bool:
    if not data.truth_rotor:
        _no_data(ax, f"{TOPIC_TRUTH} rotor_commands")
        return False
    t, u = data.truth_rotor.arrays()
    for column, name, colour in zip(columns, names, ("tab:blue", "tab:orange")):
        ax.plot(t, u[:, column], color=colour, label=name)
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("command (after saturation)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return True


def _estimate_axis(ax_pos, ax_err, data: FlightData, i: int) -> None:
    """One axis of the estimate figure: estimate and truth; the error, both with ±2σ."""
    name = ENU_AXES[i]
    t, est = data.est_pos.arrays()
    _, std = data.est_pos_std.arrays()
    band = BAND_SIGMAS * std[:, i]
    ax_pos.fill_between(
        t,
        est[:, i] - band,
        est[:, i] + band,
        color="tab:orange",
        alpha=0.3,
        lw=0,
        label=f"estimate ±{BAND_SIGMAS:g}σ",
    )
    ax_pos.plot(t, est[:, i], color="tab:orange", lw=1.0, label="estimate")
    ax_pos.set_ylabel(f"{name} [m]")
    ax_pos.grid(True, alpha=0.3)
    ax_err.set_ylabel(f"{name} error [m]")
    if not data.truth_pos:
        ax_pos.legend(loc="best", fontsize=8)
        _no_data(ax_err, f"{TOPIC_TRUTH}")
        return
    t_true, pos = data.truth_pos.arrays()
    ax_pos.plot(t_true, pos[:, i], "--", color="tab:blue", lw=1.0, label="truth")
    ax_pos.legend(loc="best", fontsize=8)
    inside = (t >= t_true[0]) & (t <= t_true[-1])
    if not inside.any():
        _no_data(ax_err, "estimate and truth do not overlap in time")
        return
    t, est_i, band = t[inside], est[inside, i], band[inside]
    err = est_i - np.interp(t, t_true, pos[:, i])
    ax_err.fill_between(
        t, -band, band, color="tab:orange", alpha=0.3, lw=0, label=f"±{BAND_SIGMAS:g}σ"
    )
    ax_err.plot(t, err, color="black", lw=0.8, label="estimate - truth")
    within = 100.0 * float(np.mean(np.abs(err) <= band))
    rms = float(np.sqrt(np.mean(err**2)))
    ax_err.set_title(f"RMS {1e3 * rms:.1f} mm, {within:.1f} % inside ±{BAND_SIGMAS:g}σ", fontsize=9)
    ax_err.grid(True, alpha=0.3)
    ax_err.legend(loc="best", fontsize=8)


def _plot_estimate(data: FlightData, title: str, output: Path, dpi: int) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 10), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 2, sharex=True)
    for i in range(3):
        _estimate_axis(axes[i, 0], axes[i, 1], data, i)
    for ax in axes[2]:
        ax.set_xlabel("sim time [s]")
    fig.suptitle(f"{title}: position estimate ({TOPIC_EST_STATE}) vs truth")
    _save(fig, output, dpi)


def estimate_plot_path(output: Path) -> Path:
    """Where the estimate figure of the overview ``output`` goes: ``<stem>_estimate<suffix>``."""
    return output.with_name(f"{output.stem}_estimate{output.suffix}")


def _save(fig, output: Path, dpi: int) -> None:
    try:
        fig.savefig(output, dpi=dpi, format="png")
    except OSError as exc:
        raise LogError(f"the plot cannot be written to {output} ({exc.strerror or exc})") from exc


@dataclass(frozen=True)
class PlotResult:
    path: Path
    panels_with_data: tuple[str, ...]
    panels_without_data: tuple[str, ...]
    estimate_path: Path | None = None  # the estimate figure, when the log has an estimate


def plot_flight(log: LogFile, output: Path, dpi: int = 110) -> PlotResult:
    """Draw the overview of ``log`` into the PNG ``output``, and the estimate figure
    (:func:`estimate_plot_path`) when the log has the estimator's state."""
    # matplotlib is imported here, not at the top: every ``mars-sitl`` command imports this
    # module, and matplotlib alone took a quarter of a second of each start (the SITL's too)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    data = load_flight(log)
    fig = Figure(figsize=(14, 12), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 2)
    status = []
    status.append(_top_view(axes[0, 0], data))
    status.append(_altitude(axes[0, 1], data))
    status.append(_tracking_error(axes[1, 0], data))
    status.append(_disturbance(axes[1, 1], data))
    axes[2, 0].set_title("rotor commands")
    status.append(_commands(axes[2, 0], data, (0, 1), ("upper rotor", "lower rotor")))
    axes[2, 1].set_title("cyclic commands")
    status.append(_commands(axes[2, 1], data, (2, 3), ("cyclic roll", "cyclic pitch")))
    run = log.metadata.get("run", {})
    title = log.path.name
    details = ", ".join(f"{k} {run[k]}" for k in ("controller", "seed") if k in run)
    if details:
        title += f" ({details})"
    if not log.complete:
        title += ", recovered by streaming read"
    fig.suptitle(title)
    _save(fig, output, dpi)
    estimate_path = None
    if data.est_pos:
        estimate_path = estimate_plot_path(output)
        _plot_estimate(data, title, estimate_path, dpi)
    with_data = tuple(name for name, ok in zip(PANELS, status) if ok)
    without = tuple(name for name, ok in zip(PANELS, status) if not ok)
    return PlotResult(output, with_data, without, estimate_path)
