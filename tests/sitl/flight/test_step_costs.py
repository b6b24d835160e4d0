"""Both SITL processes report where their step's wall time goes, in a line the bench reads."""

from __future__ import annotations

import re

from sitl_harness import running_sitl

from sim_bridge.common.step_costs import TURN_AROUND, StepCosts, parse_line
from sitl.bench.cli import critical_path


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
    # each turn-around (the peer's frame in, ours out) holds the sections between the two and
    # none of the waiting, nor the simulator's ground truth, which goes out after the step.
    # Slack below, 1 % and 1 us: the first step is sent before any answer came; above, a
    # tenth of the loop or half the process's wait, whichever is more: bookkeeping in no
    # section (the stop check, heartbeats) lies inside the turn, and on a loaded machine the
    # process may be descheduled there. A turn-around that took in the wait would be over the
    # bound by the whole wait.
    inside = {
        "fcu": ("navigator", "controller", "MAVLink pack", "send"),
        "sim_bridge": ("plant", "gusts+navigation+IMU", "MAVLink pack", "send"),
    }
    outside = {"fcu": ("waiting",), "sim_bridge": ("waiting for the FCU", "ground truth")}
    for who, items in (("fcu", fcu), ("sim_bridge", sim)):
        turn = items[TURN_AROUND]
        low = sum(items[name] for name in inside[who])
        loop = sum(us for name, us in items.items() if name != TURN_AROUND)
        high = loop - sum(items[name] for name in outside[who])
        slack = max(0.1 * loop, 0.5 * sum(items[name] for name in outside[who][:1]))
        assert 0.99 * low - 1.0 <= turn <= high + slack, (who, low, turn, high, slack, items)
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


def test_the_critical_path_is_both_turn_arounds_and_the_rest_of_the_fcu_loop() -> None:
    # the FCU's sections add up to its loop (200 us a step); its turn-around spans several
    fcu = {"waiting": 20.0, "controller": 40.0, "logging": 80.0, "parse": 60.0, TURN_AROUND: 110.0}
    sim = {"plant": 20.0, TURN_AROUND: 60.0, "waiting for the FCU": 110.0}
    assert critical_path(fcu, sim) == {
        "critical path: FCU, step in to answer out": 110.0,
        "critical path: simulator, answer in to next step out": 60.0,
        "critical path: the rest of the FCU's loop per step": 30.0,
    }
