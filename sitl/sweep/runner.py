"""Running a campaign on Dask: one task per run, rows written by the client as tasks finish.

Tasks are plain data (a dict: the campaign's JSON, the draw, the controller, the transport)
and answer plain data (an outcome dict), so they run the same on a :class:`LocalCluster` and
on a remote cluster. Nothing is pickled but those dicts; each worker builds its own flight.
A worker that dies mid-task has its task re-run elsewhere by the scheduler and is restarted by
its nanny; a task that keeps killing workers ends as a failed row.

Transports: ``inprocess`` flies :func:`sitl.simulation.simulate` inside the worker (the fast
path); ``udp`` runs ``mars-sitl fly`` as real SITL processes on ports picked free on
127.0.0.1 by the worker, so two workers never collide. Both fly the same experiment: over udp
the draw's model errors, navigation error and sensor models are the simulator's parameters at
start (:func:`udp_sim_params`) and the FCU flies on the campaign's ``nav``, so its true plant,
navigation and sensors are those of the in-process flight (statistically: the two draw their
noise from different streams).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from sim_bridge.common.params import param_specs
from sim_bridge.sensors.navigation import ROBUST_BANDWIDTH_RAD_S
from sim_bridge.sim_params import (
    DAMPING_SCALE_PARAM,
    MASS_SCALE_PARAM,
    NAV_BANDWIDTH_PARAM,
    NAV_SIGMA_PARAM,
    NAV_WHITE_PARAM,
    SimParams,
)
from sim_bridge.wire.ports import free_udp_ports
from sitl.simulation import simulate
from sitl.sweep.campaign import (
    SENSOR_SPECS,
    Campaign,
    RunDraw,
    draw_run,
    flight_config,
    gust_profile,
    parse_campaign,
)
from sitl.sweep.campaign import run_id as make_run_id
from sitl.sweep.results import ResultsFile, RunRow, run_row

TRANSPORTS = ("inprocess", "udp")
CONNECT_TIMEOUT_S = 60.0  # starting K worker processes that import numpy/scipy on 2 loaded cores
DEFAULT_CAMPAIGN_TIMEOUT_S = 24 * 3600.0
UDP_FLIGHT_TIMEOUT_S = 300.0  # wall seconds for one SITL flight of a short mission
# the draw's values that the udp transport hands to the simulator: draw field, SIM_* parameter
UDP_SIM_PARAMS = (
    ("mass_scale", MASS_SCALE_PARAM),
    ("damping_scale", DAMPING_SCALE_PARAM),
    ("nav_sigma_m", NAV_SIGMA_PARAM),  # smooth, through the in-process runner's forming filter
    ("nav_white_sigma_m", NAV_WHITE_PARAM),  # white on every step: the in-process fix noise
)
FIGURES = ("rmse_m", "max_error_m", "nav_rmse_m", "control_rmse_m")  # of an ok flight
ROOT = Path(__file__).resolve().parents[2]
# the workers' sampling profiler (every 10 ms) and GIL monitor cost CPU that the flights need
# on a small machine; nothing here reads their output
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.gil.enabled": False,
}


class SweepError(RuntimeError):
    """The campaign could not run to its end; one sentence saying why and what to do."""


@dataclass(frozen=True, slots=True)
class SweepOutcome:
    """What one ``run_campaign`` call did: counts of this call, not of the whole folder."""

    submitted: int
    skipped: int
    wall_time_s: float


# ---------------------------------------------------------------- tasks (run on workers)


def task_spec(campaign: Campaign, draw: RunDraw, controller: str, transport: str) -> dict:
    """The plain-data task of one run."""
    return {
        "campaign": campaign.source,
        "draw": draw.to_dict(),
        "controller": controller,
        "transport": transport,
    }


@lru_cache(maxsize=4)
def _campaign(source: str) -> Campaign:
    return parse_campaign(source, "campaign")


def fly_task(spec: dict) -> dict:
    """Fly one run; any error of the flight becomes a ``failed`` outcome with its reason."""
    wall0 = time.perf_counter()
    try:
        campaign = _campaign(spec["campaign"])
        draw = RunDraw.from_dict(spec["draw"])
        if spec["transport"] == "udp":
            outcome = fly_udp(campaign, draw, spec["controller"])
        else:
            outcome = fly_in_process(campaign, draw, spec["controller"])
    except Exception as exc:  # a crashed flight is a result, never lost
        outcome = {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
    return {**outcome, "wall_time_s": time.perf_counter() - wall0}


def fly_in_process(campaign: Campaign, draw: RunDraw, controller: str) -> dict:
    report = simulate(flight_config(campaign, draw, controller))
    outcome: dict[str, object] = {
        "status": "diverged" if report.diverged else "ok",
        "reason": "",
        **{key: getattr(report, key) for key in FIGURES},
        "sim_time_s": report.sim_time_s,
    }
    if report.diverged:
        outcome["reason"] = (
            f"tracking error reached the divergence bound at {report.sim_time_s:.2f} s"
        )
        outcome.update(dict.fromkeys(FIGURES))
    return outcome


def udp_sim_params(draw: RunDraw) -> dict[str, float]:
    """The simulator parameters that make a SITL flight the draw's in-process experiment.

    Only the values that differ from the simulator's defaults (a nominal draw starts the
    simulator as it always did); a smooth navigation error takes the forming filter's corner
    of the in-process runner (:func:`sitl.simulation.simulate`), whatever SIM_NAV_BW's default.
    The sensor models' values follow (SENSOR_KEYS order), by their SIM_* names.
    """
    defaults = {spec.name: spec.default for spec in param_specs(SimParams)}
    values = {
        name: getattr(draw, field)
        for field, name in UDP_SIM_PARAMS
        if getattr(draw, field) != defaults[name]
    }
    if NAV_SIGMA_PARAM in values:
        values[NAV_BANDWIDTH_PARAM] = ROBUST_BANDWIDTH_RAD_S
    for key, value in draw.sensors:
        spec = SENSOR_SPECS[key]
        if value != spec.default:
            values[spec.name] = value
    return values


def udp_fly_args(campaign: Campaign, draw: RunDraw, controller: str, gusts: Path) -> list[str]:
    """``mars-sitl fly`` arguments of one run (ports are added by the caller)."""
    args = ["fly"] if campaign.udp_mission is None else ["fly", campaign.udp_mission]
    return [
        *args,
        f"--gusts={gusts}",
        f"--controller={controller}",
        f"--nav={campaign.nav}",
        f"--seed={draw.seed}",
        f"--rate={campaign.rate_hz:g}",
        *(f"--sim-param={name}={value!r}" for name, value in udp_sim_params(draw).items()),
    ]


def fly_udp(campaign: Campaign, draw: RunDraw, controller: str) -> dict:
    """Fly the run as real SITL processes (``mars-sitl fly``) and read its JSON report."""
    with tempfile.TemporaryDirectory(prefix="mars-sweep-") as tmp:
        folder = Path(tmp)
        gusts = folder / "gusts.json"
        gusts.write_text(gust_profile(draw).to_json())
        report_path = folder / "report.json"
        sim, gcs_bind, gcs_remote, api_bind, api_remote = free_udp_ports(5)
        command = [
            sys.executable,
            "-m",
            "sitl.cli",
            *udp_fly_args(campaign, draw, controller, gusts),
            f"--report={report_path}",
            f"--log-dir={folder}",
            f"--flight-timeout={UDP_FLIGHT_TIMEOUT_S:g}",
            f"--sim-port={sim}",
            f"--gcs-bind-port={gcs_bind}",
            f"--gcs-port={gcs_remote}",
            f"--api-bind-port={api_bind}",
            f"--api-port={api_remote}",
        ]
        try:
            done = subprocess.run(
                command,
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=UDP_FLIGHT_TIMEOUT_S + 60.0,
                check=False,
            )
        except subprocess.TimeoutExpired:
            return {
                "status": "failed",
                "reason": f"SITL flight still running after {UDP_FLIGHT_TIMEOUT_S + 60:g} s",
            }
        report = json.loads(report_path.read_text()) if report_path.exists() else {}
    notes = []
    if "log_error" in report:
        notes.append(f"no tracking figures: {report['log_error']}")
    if done.returncode != 0 or not report:
        last = (done.stderr.strip().splitlines() or done.stdout.strip().splitlines() or ["?"])[-1]
        notes.insert(0, f"mars-sitl fly exit {done.returncode}: {last}")
        status = "failed"
    else:
        status = "diverged" if report.get("diverged") else "ok"
    return {
        "status": status,
        "reason": "; ".join(n for n in notes if n),
        **{key: report.get(key) for key in FIGURES},
        "sim_time_s": report.get("sim_time_s"),
    }


# ---------------------------------------------------------------- the client side


@contextlib.contextmanager
def dask_client(workers: int, scheduler: str | None) -> Iterator[object]:
    """A client of ``scheduler``, or of a fresh LocalCluster of ``workers`` processes."""
    import dask.config
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise SweepError(
                f"cannot reach the Dask scheduler {scheduler} within {CONNECT_TIMEOUT_S:g} s"
                f" ({exc})"
            ) from None
        with client:
            yield client
        return
    try:
        with dask.config.set(QUIET_WORKERS):
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                scheduler_port=0,
                # no dashboard; the scheduler's HTTP server (its health routes) still starts,
                # and None would put it on the fixed 8787, which two campaigns at once share
                dashboard_address="127.0.0.1:0",
                scheduler_kwargs={"dashboard": False},
                worker_dashboard_address=None,
                silence_logs=logging.ERROR,
                timeout=CONNECT_TIMEOUT_S,
            )
    except (OSError, TimeoutError) as exc:
        raise SweepError(
            f"the local Dask cluster of {workers} workers did not start: {exc}"
        ) from None
    with cluster, Client(cluster, timeout=CONNECT_TIMEOUT_S) as client:
        try:
            client.wait_for_workers(workers, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            up = len(client.scheduler_info()["workers"])
            raise SweepError(
                f"only {up} of {workers} workers started within {CONNECT_TIMEOUT_S:g} s"
            ) from None
        yield client


def pending_runs(campaign: Campaign, done_ids: set[str]) -> list[tuple[RunDraw, str]]:
    """Every (draw, controller) of the campaign whose row is not written yet, in order."""
    runs = []
    for index in range(campaign.draws):
        todo = [c for c in campaign.controllers if make_run_id(index, c) not in done_ids]
        if todo:
            draw = draw_run(campaign, index)
            runs.extend((draw, c) for c in todo)
    return runs


def refly_command(campaign_file: Path, index: int, controller: str) -> str:
    return f"mars-sitl simulate --campaign {campaign_file} --run {index} --controller {controller}"


def run_campaign(
    campaign: Campaign,
    results: ResultsFile,
    client: object,
    *,
    transport: str = "inprocess",
    on_row: Callable[[RunRow], None] | None = None,
    timeout_s: float = DEFAULT_CAMPAIGN_TIMEOUT_S,
) -> SweepOutcome:
    """Submit every run not in ``results``, append each row as its task finishes.

    Raises :class:`SweepError` when the runs are not all done within ``timeout_s``; the rows
    written until then stay, and running the campaign again resumes from them.
    """
    from distributed import as_completed

    wall0 = time.perf_counter()
    todo = pending_runs(campaign, results.done_ids)
    skipped = campaign.runs - len(todo)
    futures = {}
    for draw, controller in todo:
        spec = task_spec(campaign, draw, controller, transport)
        future = client.submit(fly_task, spec, pure=False)  # type: ignore[attr-defined]
        futures[future] = (draw, controller)
    try:
        for future in as_completed(futures, timeout=timeout_s):
            draw, controller = futures[future]
            try:
                outcome = future.result()
            except Exception as exc:  # KilledWorker: the run kept killing its workers
                outcome = {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
            row = run_row(
                draw,
                controller,
                transport,
                outcome,
                _refly(campaign, results, draw, controller, transport),
                nav=campaign.nav,
            )
            results.append(row)
            if on_row is not None:
                on_row(row)
    except TimeoutError:
        left = sum(1 for f in futures if not f.done())
        client.cancel(list(futures))  # type: ignore[attr-defined]
        raise SweepError(
            f"the campaign did not finish within {timeout_s:g} s: {left} of {len(futures)}"
            " runs unfinished (the finished rows are kept: run it again to resume)"
        ) from None
    return SweepOutcome(len(todo), skipped, time.perf_counter() - wall0)


def _refly(
    campaign: Campaign, results: ResultsFile, draw: RunDraw, controller: str, transport: str
) -> str:
    """The command that flies the run again: in one process, or SITL with the saved gusts."""
    if transport != "udp":
        return refly_command(results.campaign_path, draw.index, controller)
    gusts = results.out_dir / "gusts" / f"{draw.index:04d}.json"
    if not gusts.exists():
        gusts.parent.mkdir(exist_ok=True)
        gusts.write_text(gust_profile(draw).to_json())
    return " ".join(["mars-sitl", *udp_fly_args(campaign, draw, controller, gusts)])


def default_workers() -> int:
    return os.cpu_count() or 1
