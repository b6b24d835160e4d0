"""``mars-sitl run`` port and id plan: PX4 SITL's layout shifted by the instance (§1.2)."""

from __future__ import annotations

import pytest

from sim_bridge.wire.ports import VehiclePorts
from sitl.cli import build_parser, launch_plan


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
