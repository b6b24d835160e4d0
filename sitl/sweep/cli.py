"""``mars-sitl sweep``: Monte Carlo campaigns over gusts, seeds, model errors and controllers.

    mars-sitl sweep CAMPAIGN.json [--workers K | --scheduler tcp://host:8786] [--out DIR]
                    [--transport inprocess|udp] [--progress] [--timeout S]
    mars-sitl sweep --summary DIR

The steps, in order: read the campaign (refused with one sentence), open the results folder
(resuming from its rows), start or reach the Dask cluster, fly every missing run with a
progress bar on stderr, then write and print the summary table and its box plots.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from sim_bridge import arg_types
from sitl.sweep.campaign import Campaign, CampaignError, load_campaign
from sitl.sweep.results import ResultsError, ResultsFile, RunRow, read_results
from sitl.sweep.runner import (
    DEFAULT_CAMPAIGN_TIMEOUT_S,
    TRANSPORTS,
    SweepError,
    dask_client,
    default_workers,
    run_campaign,
)
from sitl.sweep.summary import format_summary, plot_summary, summarize

EXIT_BAD_INPUT = 2  # as sitl.cli, which imports this module
EXIT_SWEEP_FAILED = 1
SUMMARY_TEXT = "summary.md"
SUMMARY_PLOT = "summary.png"


def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    sweep = sub.add_parser(
        "sweep",
        help="Monte Carlo campaign: many flights over drawn gusts, seeds and model errors",
        description="Fly a campaign of runs (draws x controllers) on a Dask cluster, one CSV "
        "row per run as it finishes (an interrupted campaign resumes), then print the "
        "per-controller summary and write its box plots.",
    )
    sweep.add_argument(
        "campaign",
        nargs="?",
        default=None,
        help="campaign JSON file or bundled name (controllers_default_mission, sensors_ekf)",
    )
    sweep.add_argument(
        "--workers",
        type=arg_types.whole_number_in(1, 256, "--workers"),
        default=None,
        help="worker processes of the local cluster (default: one per core)",
    )
    sweep.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="an existing Dask scheduler (tcp://host:8786) instead of a local cluster",
    )
    sweep.add_argument(
        "--out", type=Path, default=None, help="results folder (default runs/sweep-NAME)"
    )
    sweep.add_argument(
        "--transport",
        choices=TRANSPORTS,
        default="inprocess",
        help="inprocess: the one-process runner (fast); udp: real SITL processes per flight",
    )
    sweep.add_argument(
        "--progress", action="store_true", help="show the progress bar even if not a terminal"
    )
    sweep.add_argument(
        "--timeout",
        type=arg_types.positive_float,
        default=DEFAULT_CAMPAIGN_TIMEOUT_S,
        help=f"wall seconds for the whole campaign (default {DEFAULT_CAMPAIGN_TIMEOUT_S:g})",
    )
    sweep.add_argument(
        "--summary",
        type=Path,
        default=None,
        metavar="DIR",
        help="reprint the summary of a results folder without flying anything",
    )


class Progress:
    """Runs done / total, failures and time left on stderr; a final line always."""

    def __init__(self, total: int, done: int, show: bool) -> None:
        from tqdm import tqdm

        self.failed = 0
        self.diverged = 0
        self._bar = tqdm(
            total=total,
            initial=done,
            unit="run",
            desc="sweep",
            file=sys.stderr,
            disable=not show,
            dynamic_ncols=True,
        )

    def update(self, row: RunRow) -> None:
        self.failed += row.status == "failed"
        self.diverged += row.status == "diverged"
        self._bar.set_postfix_str(f"{self.failed} failed, {self.diverged} diverged", refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        self._bar.close()


class SweepInputError(Exception):
    """Bad input to ``sweep``: printed as one sentence, exit code 2 (as every command)."""


def _cli_error(text: str) -> Exception:
    return SweepInputError(text)


def check_scheduler(address: str) -> None:
    """Refuse a malformed ``--scheduler`` address before anything starts."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(location)
    except ValueError as exc:
        raise _cli_error(f"--scheduler {address}: {exc}") from None


def default_out(campaign: Campaign) -> Path:
    return Path("runs") / f"sweep-{campaign.name}"


def write_summary(out_dir: Path, campaign: Campaign, rows: list[RunRow]) -> str:
    """Write ``summary.md`` and ``summary.png`` in ``out_dir``; return the table."""
    title = (
        f"Campaign {campaign.name}: {campaign.draws} draws x {len(campaign.controllers)}"
        f" controllers on {Path(campaign.trajectory).name}, {campaign.duration_s:.1f} s at"
        f" {campaign.rate_hz:g} Hz, campaign seed {campaign.seed}, navigation {campaign.nav}"
    )
    text = format_summary(title, summarize(rows, campaign.controllers))
    try:
        (out_dir / SUMMARY_TEXT).write_text(text + "\n")
        plot_summary(rows, campaign.controllers, out_dir / SUMMARY_PLOT)
    except OSError as exc:
        raise _cli_error(f"cannot write the summary in {out_dir}: {exc.strerror or exc}") from None
    return text


def run_summary_only(out_dir: Path) -> int:
    try:
        campaign, rows = read_results(out_dir)
    except ResultsError as exc:
        raise _cli_error(str(exc)) from None
    print(write_summary(out_dir, campaign, rows))
    print(f"  plot              {out_dir / SUMMARY_PLOT}")
    return 0


def run_sweep(args: argparse.Namespace) -> int:
    try:
        return _sweep(args)
    except SweepInputError as exc:
        print(f"mars-sitl: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _sweep(args: argparse.Namespace) -> int:
    if args.summary is not None:
        if args.campaign is not None:
            raise _cli_error("--summary DIR reprints a results folder: give no campaign file")
        return run_summary_only(args.summary)
    if args.campaign is None:
        raise _cli_error("sweep needs a campaign file (or --summary DIR)")
    if args.scheduler is not None and args.workers is not None:
        raise _cli_error("--workers sizes the local cluster: it cannot go with --scheduler")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    try:
        campaign = load_campaign(args.campaign)
    except CampaignError as exc:
        raise _cli_error(str(exc)) from None
    out_dir = args.out if args.out is not None else default_out(campaign)
    workers = args.workers if args.workers is not None else default_workers()
    try:
        results = ResultsFile(out_dir, campaign)
    except ResultsError as exc:
        raise _cli_error(str(exc)) from None
    wall0 = time.perf_counter()
    with results:
        already = len(results.done_ids)
        where = args.scheduler or f"a local cluster of {workers} workers"
        print(
            f"mars-sitl sweep: {campaign.name}, {campaign.runs} runs ({already} already done)"
            f" on {where}, transport {args.transport}, rows in {results.path}",
            file=sys.stderr,
        )
        progress = Progress(campaign.runs, already, args.progress or sys.stderr.isatty())
        try:
            if already < campaign.runs:
                with dask_client(workers, args.scheduler) as client:
                    run_campaign(
                        campaign,
                        results,
                        client,
                        transport=args.transport,
                        on_row=progress.update,
                        timeout_s=args.timeout,
                    )
        except SweepError as exc:
            print(f"mars-sitl: {exc}", file=sys.stderr)
            return EXIT_SWEEP_FAILED
        finally:
            progress.close()
        rows = results.rows
    print(write_summary(out_dir, campaign, rows))
    print(f"  plot              {out_dir / SUMMARY_PLOT}")
    failed = sum(r.status == "failed" for r in rows)
    diverged = sum(r.status == "diverged" for r in rows)
    print(
        f"mars-sitl sweep: {len(rows)}/{campaign.runs} runs done ({len(rows) - already} flown"
        f" now, {already} resumed), {diverged} diverged, {failed} failed,"
        f" {time.perf_counter() - wall0:.1f} s wall",
        file=sys.stderr,
    )
    return 0
