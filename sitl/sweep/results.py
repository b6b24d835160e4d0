"""The results of a campaign: one CSV row per finished run, appended as it finishes.

``DIR/runs.csv`` gets its header once and then one flushed, fsynced line per run, so a killed
campaign keeps every row it wrote; a torn last line (the process died mid-write) is cut off on
resume. ``DIR/campaign.json`` is the campaign the rows belong to: resuming into a folder that
holds another campaign's rows is refused rather than mixed. Floats are written with ``repr`` so
a row read back is the row written, bit for bit.

A rows file written before a column existed is still read and resumed in its own layout: the
``nav_white_sigma_m`` column reads 0.0 and the ``nav`` and sensor columns (added with
``"nav": "ekf"`` campaigns) read ``ideal`` and the sensor rows' defaults, which is all such a
campaign could draw; ``nav_rmse_m`` and ``control_rmse_m`` (figures, not draws) read empty,
and an older layout leaves them out of the rows it appends.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO

from sitl.sweep.campaign import (
    DEFAULT_SENSORS,
    SENSOR_KEYS,
    Campaign,
    CampaignError,
    RunDraw,
    parse_campaign,
    run_id,
)

ROWS_NAME = "runs.csv"
CAMPAIGN_NAME = "campaign.json"
STATUSES = ("ok", "diverged", "failed")


class ResultsError(ValueError):
    """The results folder cannot be used; one sentence naming the path."""


@dataclass(frozen=True, slots=True)
class RunRow:
    """One run of a campaign: what it flew, how it ended, and how to fly it again."""

    run_id: str
    index: int
    controller: str
    seed: int
    wind_speed_mps: float
    wind_from_deg: float
    turbulence_sigma_mps: float
    gust_events: int
    gust_peak_mps: float
    mass_scale: float
    damping_scale: float
    nav_sigma_m: float
    nav_white_sigma_m: float
    nav: str  # what the controller flew on: ideal or ekf (the campaign's)
    # the sensor models' SIM_* values (campaign.SENSOR_KEYS, by SimParams field)
    vio_pos_sigma_m: float
    vio_vel_sigma_mps: float
    vio_pos_walk: float
    vio_yaw_walk: float
    range_noise_m: float
    accel_noise_mps2: float
    gyro_noise_rad_s: float
    accel_bias_mps2: float
    accel_bias_walk: float
    gyro_bias_rad_s: float
    gyro_bias_walk: float
    transport: str
    status: str  # ok / diverged / failed
    reason: str
    rmse_m: float | None  # None when the flight produced no figure (failed, or diverged)
    max_error_m: float | None
    nav_rmse_m: float | None  # the navigation flown on against the truth
    control_rmse_m: float | None  # the reference against the navigation flown on
    sim_time_s: float | None
    wall_time_s: float | None  # not part of the summary table: it depends on the machine
    gusts_json: str  # every drawn gust event: t0_s, amp_mps, toward_deg, length_s
    refly: str  # the command that flies this run again


def run_row(
    draw: RunDraw,
    controller: str,
    transport: str,
    outcome: dict[str, object],
    refly: str,
    nav: str = "ideal",
) -> RunRow:
    """The row of one finished run: its draw, the task's ``outcome`` dict, the re-fly command
    and the campaign's ``nav``."""
    return RunRow(
        run_id=run_id(draw.index, controller),
        index=draw.index,
        controller=controller,
        seed=draw.seed,
        wind_speed_mps=draw.wind_speed_mps,
        wind_from_deg=draw.wind_from_deg,
        turbulence_sigma_mps=draw.turbulence_sigma_mps,
        gust_events=len(draw.gusts),
        gust_peak_mps=max((g.amp_mps for g in draw.gusts), default=0.0),
        mass_scale=draw.mass_scale,
        damping_scale=draw.damping_scale,
        nav_sigma_m=draw.nav_sigma_m,
        nav_white_sigma_m=draw.nav_white_sigma_m,
        nav=nav,
        **draw.sensor_values,
        transport=transport,
        status=str(outcome["status"]),
        reason=str(outcome.get("reason", "")),
        rmse_m=_figure(outcome.get("rmse_m")),
        max_error_m=_figure(outcome.get("max_error_m")),
        nav_rmse_m=_figure(outcome.get("nav_rmse_m")),
        control_rmse_m=_figure(outcome.get("control_rmse_m")),
        sim_time_s=_figure(outcome.get("sim_time_s")),
        wall_time_s=_figure(outcome.get("wall_time_s")),
        gusts_json=json.dumps([dataclasses.asdict(g) for g in draw.gusts]),
        refly=refly,
    )


def _figure(value: object) -> float | None:
    if not isinstance(value, int | float) or isinstance(value, bool):
        return None
    return float(value) if math.isfinite(value) else None


FIELDS = tuple(f.name for f in dataclasses.fields(RunRow))
_TYPES = {f.name: f.type for f in dataclasses.fields(RunRow)}
assert set(SENSOR_KEYS) <= set(FIELDS), "a sensor key without its column"
# the columns added since the first rows files, and the value their rows read as: the draws'
# (an older layout cannot hold a row that drew another value) ...
_ADDED_DRAWS = {"nav_white_sigma_m": 0.0, "nav": "ideal", **dict(DEFAULT_SENSORS)}
# ... and the figures' (an older layout appends its rows without them)
_ADDED_FIGURES = {"nav_rmse_m": None, "control_rmse_m": None}
_ADDED = {**_ADDED_DRAWS, **_ADDED_FIGURES}
FIELDS_BEFORE_SENSORS = tuple(f for f in FIELDS if f not in set(_ADDED) - {"nav_white_sigma_m"})
FIELDS_BEFORE_NAV_WHITE = tuple(f for f in FIELDS if f not in _ADDED)
LAYOUTS = (FIELDS, FIELDS_BEFORE_SENSORS, FIELDS_BEFORE_NAV_WHITE)


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def row_line(row: RunRow, fields: tuple[str, ...] = FIELDS) -> str:
    """The CSV line of ``row`` (with its newline) in the column layout ``fields``."""
    dropped = [
        f for f in FIELDS if f not in fields and f in _ADDED_DRAWS and getattr(row, f) != _ADDED[f]
    ]
    if dropped:  # never silently: an older layout cannot hold what this row drew
        raise ResultsError(f"row {row.run_id}: an older rows file has no column {dropped[0]}")
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(getattr(row, f)) for f in fields])
    return buf.getvalue()


def header_line(fields: tuple[str, ...] = FIELDS) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(fields)
    return buf.getvalue()


def rows_layout(text: str) -> tuple[str, ...]:
    """The column layout of a rows file's text: its header's (the current one when empty)."""
    header = next(csv.reader(io.StringIO(text)), None)
    if header is None:
        return FIELDS
    return next((layout for layout in LAYOUTS if tuple(header) == layout), tuple(header))


def _parse_cell(name: str, text: str) -> object:
    kind = _TYPES[name]
    if kind == "int":
        return int(text)
    if kind in ("float", "float | None"):
        return None if text == "" else float(text)
    return text


def parse_rows(text: str, name: str) -> list[RunRow]:
    """The rows of a results file's complete lines; a bad complete line is an error."""
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    fields = tuple(header)
    if fields not in LAYOUTS:
        raise ResultsError(f"{name}: not a results file of this version (header differs)")
    rows = []
    for line_no, cells in enumerate(reader, start=2):
        try:
            if len(cells) != len(fields):
                raise ValueError(f"{len(cells)} fields instead of {len(fields)}")
            values = {**_ADDED, **{f: _parse_cell(f, c) for f, c in zip(fields, cells)}}
            row = RunRow(**values)  # type: ignore[arg-type]
            if row.status not in STATUSES:
                raise ValueError(f"status {row.status!r}")
        except ValueError as exc:
            raise ResultsError(f"{name}: line {line_no} is not a run row ({exc})") from None
        rows.append(row)
    return rows


def unique_rows(rows: list[RunRow]) -> list[RunRow]:
    """One row per run id (the first written), sorted by draw index then controller."""
    seen: dict[str, RunRow] = {}
    for row in rows:
        seen.setdefault(row.run_id, row)
    return sorted(seen.values(), key=lambda r: (r.index, r.controller))


def _complete_text(path: Path) -> str:
    """The file's text up to its last newline; a torn tail is cut off the file itself."""
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end != len(data):
        with open(path, "r+b") as stream:
            stream.truncate(end)
    return data[:end].decode("utf-8")


def read_results(out_dir: Path) -> tuple[Campaign, list[RunRow]]:
    """The campaign and the rows of a results folder (for ``--summary``); reads only."""
    campaign_file = out_dir / CAMPAIGN_NAME
    rows_file = out_dir / ROWS_NAME
    try:
        campaign = parse_campaign(campaign_file.read_text(), str(campaign_file), out_dir)
        data = rows_file.read_bytes()
    except OSError as exc:
        raise ResultsError(
            f"{out_dir}: not a campaign results folder ({exc.filename}: {exc.strerror or exc})"
        ) from None
    except CampaignError as exc:
        raise ResultsError(str(exc)) from None
    end = data.rfind(b"\n") + 1
    return campaign, unique_rows(parse_rows(data[:end].decode("utf-8"), str(rows_file)))


class ResultsFile:
    """The rows file of one campaign in ``out_dir``, open for appending; a context manager."""

    def __init__(self, out_dir: Path, campaign: Campaign) -> None:
        self.out_dir = out_dir
        self.path = out_dir / ROWS_NAME
        self.campaign_path = out_dir / CAMPAIGN_NAME
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            self._claim(campaign)
            existing = _complete_text(self.path) if self.path.exists() else ""
            self.rows = unique_rows(parse_rows(existing, str(self.path)))
            self.fields = rows_layout(existing)  # appended rows keep the file's own layout
            # held open across appends and closed by close() / __exit__
            self._stream: IO[str] = open(self.path, "a", encoding="utf-8", newline="")  # noqa: SIM115
            if not existing:
                self._write(header_line())
        except OSError as exc:
            where = exc.filename or out_dir
            raise ResultsError(f"--out {where}: {exc.strerror or exc}") from None

    def _claim(self, campaign: Campaign) -> None:
        """Write ``campaign.json``, or check that the one there is this campaign."""
        if self.campaign_path.exists():
            if self.campaign_path.read_text() != campaign.source:
                raise ResultsError(
                    f"--out {self.out_dir} holds the results of another campaign"
                    f" ({self.campaign_path} differs); choose another folder"
                )
            return
        self.campaign_path.write_text(campaign.source)

    @property
    def done_ids(self) -> set[str]:
        return {r.run_id for r in self.rows}

    def _write(self, text: str) -> None:
        self._stream.write(text)
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def append(self, row: RunRow) -> None:
        """Write ``row`` now: flushed to the disk before this returns."""
        self._write(row_line(row, self.fields))
        self.rows.append(row)

    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> ResultsFile:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
