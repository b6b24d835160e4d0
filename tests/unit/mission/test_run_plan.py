"""``mars-sitl run`` port and id plan: PX4 SITL's layout shifted by the instance (§1.2), and
the simulator parameters it starts with (``--sim-param``)."""

from __future__ import annotations

import pytest

from sim_bridge.wire.ports import VehiclePorts
from sitl.cli import build_parser, launch_plan, main


@pytest.mark.parametrize(
    ("instance", "ports", "sysid"),
    [
        (0, VehiclePorts(4560, 18570, 14550, 14580, 14540), 1),
        (3, VehiclePorts(4563, 18573, 14550, 14583, 14543), 4),
        (12, VehiclePorts(4572, 18582, 14550, 14592, 14549), 13),  # API remote capped as PX4
    ],
)
def test_instance_shifts_every_port_and_the_system_id(
    instance: int, ports: VehiclePorts, sysid: int
) -> None:
    plan = launch_plan(build_parser().parse_args(["run", f"--instance={instance}"]))
    assert plan.ports == ports
    assert plan.sysid == sysid
    # the children are told every port explicitly, so they cannot disagree with the banner
    assert f"--port={ports.sim}" in plan.sim_args
    assert f"--sim-port={ports.sim}" in plan.fcu_args
    assert f"--gcs-bind-port={ports.gcs_bind}" in plan.fcu_args
    assert f"--api-port={ports.api_remote}" in plan.fcu_args
    assert f"--sysid={sysid}" in plan.sim_args and f"--sysid={sysid}" in plan.fcu_args
    assert f"127.0.0.1:{ports.gcs_bind} -> 127.0.0.1:{ports.gcs_remote}" in plan.banner


def test_explicit_ports_and_sysid_win_over_the_instance() -> None:
    args = ["run", "--instance=2", "--sysid=42", "--gcs-port=15000", "--api-port=15001"]
    plan = launch_plan(build_parser().parse_args(args))
    assert (plan.ports.gcs_remote, plan.ports.api_remote, plan.ports.sim) == (15000, 15001, 4562)
    assert plan.sysid == 42


def test_duration_becomes_a_step_count_for_the_simulator() -> None:
    plan = launch_plan(build_parser().parse_args(["run", "--duration=2.5", "--rate=200"]))
    assert "--max-steps=500" in plan.sim_args


@pytest.mark.parametrize(
    "bad", [["--instance=100"], ["--sysid=0"], ["--gcs-port=70000"], ["--speed=0"], ["--speed=x"]]
)
def test_bad_run_options_are_refused(bad: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["run", *bad])
    assert exc.value.code == 2


def test_sim_params_go_to_the_simulator_exactly_and_to_the_log() -> None:
    """Given --sim-param values, the simulator starts with them (repr: the float typed, bit for
    bit), the FCU writes them into the log's metadata, and the banner shows them."""
    args = [
        "run",
        "--sim-param=SIM_MASS_SCL=0.9870500527108048",
        "--sim-param",
        "SIM_NAV_WHITE=2e-3",
    ]
    plan = launch_plan(build_parser().parse_args(args))
    assert "--param=SIM_MASS_SCL=0.9870500527108048" in plan.sim_args
    assert "--param=SIM_NAV_WHITE=0.002" in plan.sim_args
    assert "--sim-param=SIM_MASS_SCL=0.9870500527108048" in plan.fcu_args
    assert "sim params SIM_MASS_SCL=0.9870500527108048 SIM_NAV_WHITE=0.002" in plan.banner
    plain = launch_plan(build_parser().parse_args(["run"]))
    assert not any("param" in a for a in (*plain.sim_args, *plain.fcu_args)), plain
    assert "sim params" not in plain.banner


@pytest.mark.parametrize("command", ["run", "fly"])
@pytest.mark.parametrize(
    ("bad", "words"),
    [
        ("SIM_FOO=1", "unknown simulator parameter 'SIM_FOO'"),
        ("SIM_MASS_SCL=nan", "parameter SIM_MASS_SCL must be finite, got nan"),
        ("SIM_DAMP_SCL=5.5", "parameter SIM_DAMP_SCL = 5.5 is outside [0, 5]"),
        ("SIM_SEED=3", "SIM_SEED is set by --seed"),
    ],
)
def test_a_bad_sim_param_is_a_usage_error_naming_it(
    command: str, bad: str, words: str, capsys
) -> None:
    with pytest.raises(SystemExit) as exc:
        main([command, f"--sim-param={bad}"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --sim-param" in err and words in err, err


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (
            ["run", "--sim-param=SIM_MASS_SCL=0.9", "--sim-param=SIM_MASS_SCL=1.1"],
            "--sim-param SIM_MASS_SCL is given twice",
        ),
        (
            ["run", "--gusts=S1_light", "--sim-param=SIM_WIND_SPD=3"],
            "--sim-param SIM_WIND_SPD replaces the gust profile by a steady wind: it needs"
            " --gusts calm",
        ),
        (["fly", "--sim-param=SIM_WIND_TURB=1"], "SIM_WIND_TURB replaces the gust profile"),
    ],
)
def test_contradicting_sim_params_are_refused_before_anything_starts(
    argv: list[str], words: str, capsys
) -> None:
    assert main(argv) == 2
    printed = capsys.readouterr()
    assert words in printed.err and "Traceback" not in printed.err, printed.err
    assert "mars-sitl: vehicle" not in printed.out, "SITL was started"
