"""``--texture`` of ``mars-sitl run`` and ``fly``: the ground under the visual odometry goes to
the simulator, a file by its absolute path, and a bad profile is refused before anything
starts."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl.cli import build_parser, launch_plan
from sitl.launch_plan import CliError


@pytest.mark.parametrize("command", ["run", "fly"])
def test_texture_defaults_to_uniform_and_a_bundled_name_reaches_the_simulator(
    command: str,
) -> None:
    plain = launch_plan(build_parser().parse_args([command]))
    assert "--texture=uniform" in plain.sim_args
    assert "texture" not in plain.banner
    sand = launch_plan(build_parser().parse_args([command, "--texture=sand_strip"]))
    assert "--texture=sand_strip" in sand.sim_args
    assert "texture   sand_strip" in sand.banner


def test_a_texture_file_is_passed_by_its_absolute_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "strip.json").write_text(
        '{"name": "strip", "regions": '
        '[{"east_m": [5.0, 9.0], "north_m": [-5.0, 5.0], "texture": 0.0}]}'
    )
    monkeypatch.chdir(tmp_path)
    plan = launch_plan(build_parser().parse_args(["fly", "--texture=strip.json"]))
    assert f"--texture={tmp_path / 'strip.json'}" in plan.sim_args


def test_a_bad_texture_profile_is_refused_by_name(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "bad", "regions": [{"east_m": [9.0, 5.0]}]}')
    with pytest.raises(CliError, match=r"bad\.json"):
        launch_plan(build_parser().parse_args(["run", f"--texture={bad}"]))
    with pytest.raises(CliError, match="no_such_texture"):
        launch_plan(build_parser().parse_args(["run", "--texture=no_such_texture"]))
