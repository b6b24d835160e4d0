"""The ``mars-gcs`` command line: a scriptable ground station for mars-sitl (or any PX4-like
vehicle) over MAVLink 2.

Every command connects (``--connect``, default ``udpin:127.0.0.1:14550`` where SITL's GCS link
sends), waits for the vehicle's heartbeat, does one thing and exits 0, or prints one sentence
and exits non-zero: 1 when the vehicle refused or did not answer, 2 for bad input (an invalid
mission or parameter file is refused before anything is sent). ``--signing-key FILE`` signs
every frame (MAVLink 2 signing) and ignores frames from the vehicle not signed with that key.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from gcs import commands
from gcs.fly import DEFAULT_FLIGHT_TIMEOUT_S, FlightOutcome, fly_mission
from gcs.ftp_client import upload_gust_profile
from gcs.link import AUTOPILOT_COMPONENT_ID, DEFAULT_URL, SIM_COMPONENT_ID, GcsError, GcsLink
from gcs.mission_client import clear_mission, download_mission, upload_plan
from gcs.mission_files import (
    MissionFile,
    MissionFileError,
    check_mission,
    load_mission_file,
    to_plan,
    to_wpl,
)
from gcs.monitor import run_monitor
from gcs.offboard import DEFAULT_RATE_HZ, TrajectoryFileError, fly_offboard, load_trajectory_csv
from gcs.param_client import apply_params, get_param, list_params, set_param, to_rows
from gcs.params_file import ParamsFileError, load_params_file, save_params_file
from gcs.recording import GcsRecording
from sim_bridge.arg_types import finite_float, positive_float, system_id
from sim_bridge.wire.signing import SigningKeyError, load_key_file

EXIT_VEHICLE = 1
EXIT_BAD_INPUT = 2
COMPONENTS = {"fcu": AUTOPILOT_COMPONENT_ID, "sim": SIM_COMPONENT_ID}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mars-gcs", description="Ground station for mars-sitl over MAVLink 2."
    )
    parser.add_argument(
        "--connect", default=DEFAULT_URL, help=f"pymavlink URL (default {DEFAULT_URL})"
    )
    parser.add_argument("--sysid", type=system_id, default=None, help="vehicle system id")
    parser.add_argument(
        "--timeout", type=positive_float, default=10.0, help="seconds to wait for the vehicle"
    )
    parser.add_argument(
        "--signing-key",
        type=Path,
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key file (32 raw bytes or 64 hex digits)",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    mission = sub.add_parser("mission", help="upload, download or clear the mission")
    msub = mission.add_subparsers(dest="action", required=True)
    msub.add_parser("upload", help="upload a .plan or QGC WPL 110 file").add_argument(
        "file", type=Path
    )
    msub.add_parser("download", help="download to a .plan or .waypoints file").add_argument(
        "file", type=Path
    )
    msub.add_parser("clear", help="clear the vehicle's mission")

    gusts = sub.add_parser("gusts", help="send a gust profile to the simulator (MAVLink FTP)")
    gsub = gusts.add_subparsers(dest="action", required=True)
    gsub.add_parser("upload", help="upload and apply a mars-gust-profile JSON").add_argument(
        "file", type=Path
    )

    for name, text in (("arm", "arm"), ("disarm", "disarm")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--force", action="store_true", help="skip the checks (21196)")
    sub.add_parser("takeoff", help="take off to ALT metres above ground").add_argument(
        "altitude_m", type=positive_float, metavar="ALT"
    )
    sub.add_parser("start", help="start the mission (arms and takes off on the ground)")
    sub.add_parser("hold", help="hold position")
    sub.add_parser("rtl", help="return to launch and land")
    sub.add_parser("land", help="land here")
    sub.add_parser("mode", help=f"set a mode ({commands.MODE_NAMES})").add_argument("name")

    params = sub.add_parser("params", help="list, get, set, save or load parameters")
    params.add_argument(
        "--component",
        choices=(*COMPONENTS, "all"),
        default="fcu",
        help="fcu (1), sim (25) or all (list/save only)",
    )
    psub = params.add_subparsers(dest="action", required=True)
    psub.add_parser("list")
    psub.add_parser("get").add_argument("name")
    pset = psub.add_parser("set")
    pset.add_argument("name")
    pset.add_argument("value", type=finite_float)
    psub.add_parser("save", help="save to a QGC .params file").add_argument("file", type=Path)
    psub.add_parser("load", help="set every value of a QGC .params file").add_argument(
        "file", type=Path
    )

    monitor = sub.add_parser("monitor", help="live status: mode, position, tracking, link")
    monitor.add_argument("--duration", type=positive_float, default=None, help="wall seconds")

    fly = sub.add_parser("fly", help="upload, arm, fly the mission, wait for landing, report")
    fly.add_argument("mission", type=Path)
    fly.add_argument("--gusts", type=Path, default=None, help="gust profile to upload first")
    fly.add_argument("--record", type=Path, default=None, help="record the link to FILE.mcap")
    fly.add_argument("--report", type=Path, default=None, help="write the report as JSON")
    fly.add_argument(
        "--flight-timeout",
        type=positive_float,
        default=DEFAULT_FLIGHT_TIMEOUT_S,
        help=f"wall seconds for the whole flight (default {DEFAULT_FLIGHT_TIMEOUT_S:g})",
    )
    offboard = sub.add_parser(
        "offboard",
        help="stream a trajectory CSV (t, px..pz, vx..vz, ax..az NED, optional yaw deg) in"
        " OFFBOARD mode, then hold; reports the tracking error",
    )
    offboard.add_argument("file", type=Path)
    offboard.add_argument(
        "--rate",
        type=positive_float,
        default=DEFAULT_RATE_HZ,
        help=f"setpoints per second of wall time (default {DEFAULT_RATE_HZ:g}, as MAVSDK)",
    )
    return parser


def _say(text: str) -> None:
    print(text, flush=True)


def _progress(what: str) -> Callable[[int, int], None]:
    def report(done: int, total: int) -> None:
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{what} {done}/{total}")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()

    return report


def _checked_mission(path: Path) -> MissionFile:
    mission = load_mission_file(path)
    check_mission(mission, path.name)
    return mission


def _mission(link: GcsLink, args: argparse.Namespace) -> int:
    if args.action == "upload":
        mission = _checked_mission(args.file)
        upload_plan(
            link,
            mission.items,
            mission.fence,
            mission.rally,
            progress=_progress("uploading item"),
        )
        extra = "".join(
            f", {len(part)} {name}"
            for part, name in ((mission.fence, "fence items"), (mission.rally, "rally points"))
            if part
        )
        _say(f"uploaded {len(mission.items)} items{extra} from {args.file}")
    elif args.action == "download":
        items = download_mission(link, progress=_progress("downloading item"))
        mission = MissionFile(items=tuple(items), home=None, source_format="plan")
        wpl = args.file.suffix.lower() in (".waypoints", ".txt", ".wpl")
        text = to_wpl(mission) if wpl else to_plan(mission)
        _write_text(args.file, text)
        _say(f"downloaded {len(items)} items to {args.file}")
    else:
        clear_mission(link)
        _say("mission cleared")
    return 0


def _write_text(path: Path, text: str) -> None:
    try:
        path.write_text(text)
    except OSError as exc:
        raise GcsError(f"cannot write {path}: {exc.strerror or exc}") from None


def _params(link: GcsLink, args: argparse.Namespace) -> int:
    names = list(COMPONENTS.values()) if args.component == "all" else [COMPONENTS[args.component]]
    if SIM_COMPONENT_ID in names:
        link.wait_component(SIM_COMPONENT_ID, args.timeout)
    if args.action in ("list", "save"):
        values = []
        for component in names:
            values += list_params(link, component, progress=_progress("parameter"))
        if args.action == "list":
            for p in values:
                _say(f"{p.component:3d} {p.name:<16} {p.value:g}")
        else:
            save_params_file(args.file, to_rows(values, link.target[0]))
            _say(f"saved {len(values)} parameters to {args.file}")
        return 0
    if args.component == "all":
        raise ParamsFileError("--component all is for list and save; name fcu or sim")
    component = names[0]
    if args.action == "get":
        p = get_param(link, args.name, component)
        _say(f"{p.name} = {p.value:g}")
    elif args.action == "set":
        p = set_param(link, args.name, args.value, component)
        _say(f"{p.name} = {p.value:g}")
    else:
        rows = load_params_file(args.file)
        result = apply_params(link, rows, progress=_progress("parameter"))
        _say(
            f"loaded {args.file}: {result.set_count} set, {result.unchanged_count} unchanged, "
            f"{result.refused_count} refused"
        )
        for sentence in result.refused:
            _say(f"  refused: {sentence}")
        if result.refused:
            return EXIT_VEHICLE
    return 0


def outcome_json(outcome: FlightOutcome) -> dict[str, object]:
    return {
        "mission_items_total": outcome.mission_items_total,
        "mission_items_reached": outcome.mission_items_reached,
        "landed": outcome.landed,
        "wall_time_s": outcome.wall_time_s,
        "gusts": outcome.gust_status,
        "tracking_rmse_telemetry_m": outcome.tracking_rmse_telemetry_m,
    }


def _fly(link: GcsLink, args: argparse.Namespace) -> int:
    mission = _checked_mission(args.mission)
    recording = GcsRecording(link, args.record) if args.record is not None else None
    try:
        outcome = fly_mission(
            link, mission, gusts=args.gusts, say=_say, timeout_s=args.flight_timeout
        )
    finally:
        if recording is not None:
            recording.close()
    report = outcome_json(outcome)
    _say(
        f"mission {outcome.mission_items_reached}/{outcome.mission_items_total} items reached, "
        f"{'landed' if outcome.landed else 'NOT landed'}, {outcome.wall_time_s:.1f} s"
    )
    if outcome.tracking_rmse_telemetry_m is not None:
        _say(f"tracking RMSE (telemetry) {1e3 * outcome.tracking_rmse_telemetry_m:.1f} mm")
    if recording is not None:
        _say(f"recorded to {recording.path}")
    if args.report is not None:
        _write_text(args.report, json.dumps(report, indent=2) + "\n")
    return 0 if outcome.completed else EXIT_VEHICLE


def _simple(link: GcsLink, args: argparse.Namespace) -> int:
    name = args.command
    if name == "arm":
        commands.arm(link, args.force)
    elif name == "disarm":
        commands.disarm(link, args.force)
    elif name == "takeoff":
        commands.takeoff(link, args.altitude_m)
    elif name == "start":
        commands.start_mission(link)
    elif name == "hold":
        commands.hold(link)
    elif name == "rtl":
        commands.return_to_launch(link)
    elif name == "land":
        commands.land(link)
    elif name == "mode":
        commands.set_mode(link, commands.mode_by_name(args.name))
    _say(f"{name}: accepted")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.command == "mode":
        commands.mode_by_name(args.name)  # refuse a typo before connecting
    if args.command == "fly":
        _checked_mission(args.mission)
    trajectory = load_trajectory_csv(args.file) if args.command == "offboard" else None
    key = None
    if args.signing_key is not None:
        key = load_key_file(
            args.signing_key, warn=lambda text: print(f"mars-gcs: {text}", file=sys.stderr)
        )
    with GcsLink(args.connect, target_system=args.sysid, signing_key=key) as link:
        link.wait_vehicle(args.timeout)
        if args.command == "mission":
            return _mission(link, args)
        if args.command == "gusts":
            link.wait_component(SIM_COMPONENT_ID, args.timeout)
            result = upload_gust_profile(link, args.file)
            _say(f"gusts: {result.summary()}")
            return 0
        if args.command == "params":
            return _params(link, args)
        if args.command == "monitor":
            return run_monitor(link, args.duration)
        if args.command == "fly":
            return _fly(link, args)
        if trajectory is not None:
            outcome = fly_offboard(link, trajectory, rate_hz=args.rate, say=_say)
            _say(f"offboard: {outcome.summary()}")
            return 0
        return _simple(link, args)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except (
        MissionFileError,
        ParamsFileError,
        SigningKeyError,
        TrajectoryFileError,
        commands.UnknownModeError,
    ) as exc:
        print(f"mars-gcs: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except GcsError as exc:
        print(f"mars-gcs: {exc}", file=sys.stderr)
        return EXIT_VEHICLE
    except KeyboardInterrupt:
        print("mars-gcs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
