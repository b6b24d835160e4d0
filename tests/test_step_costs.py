"""Both SITL processes report where their step's wall time goes, in a line the bench reads."""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sitl_harness import running_sitl

from sim_bridge.step_costs import StepCosts, parse_line


def test_a_costs_line_reads_back() -> None:
    costs = StepCosts()
    costs.add("gusts+navigation+IMU", 0.0012)
    costs.add("MAVLink pack", 0.0030)
    costs.add("MAVLink pack", 0.0010)
    assert parse_line(costs.line("sim_bridge", 100)) == (
        "sim_bridge",
        100,
        {"gusts+navigation+IMU": 12.0, "MAVLink pack": 40.0},
    )
    assert parse_line("sim_bridge: 100 steps, 0 stalls") is None


def test_both_processes_print_their_step_costs() -> None:
    with running_sitl(speed="max", extra=("--duration=2",)) as sitl:
        sitl.process.wait(60)
    found = {who: (steps, items) for who, steps, items in filter(None, map(parse_line, sitl.lines))}
    assert set(found) == {"sim_bridge", "fcu"}, sitl.lines[-8:]
    sim_steps, sim = found["sim_bridge"]
    fcu_steps, fcu = found["fcu"]
    assert sim_steps == 800, sim_steps  # 2 s at 400 Hz
    assert abs(fcu_steps - sim_steps) <= 1, (fcu_steps, sim_steps)
    for section in ("plant", "gusts+navigation+IMU", "MAVLink pack", "MAVLink parse"):
        assert sim.get(section, 0.0) > 0.0, (section, sim)
    for section in ("navigator", "controller", "MAVLink pack", "MAVLink parse", "telemetry"):
        assert fcu.get(section, 0.0) > 0.0, (section, fcu)
    # and how they waited: every step's frame came after a wait of either way
    for who, steps in (("sim_bridge", sim_steps), ("fcu", fcu_steps)):
        waits = [
            re.match(rf"{who}: waiting: (\d+) waits, \d+ with .*, (\d+) % of the others", s)
            for s in sitl.lines
        ]
        found_waits = [m for m in waits if m]
        assert len(found_waits) == 1, (who, sitl.lines[-8:])
        count, spun_pct = int(found_waits[0][1]), int(found_waits[0][2])
        assert count >= steps - 1 and 0 <= spun_pct <= 100, (who, count, steps, spun_pct)
