"""Starting and stopping the two SITL processes (sitl.launcher), with real child processes.

The children are small Python modules written to a temporary directory put on PYTHONPATH, so
``start_child`` runs them exactly as it runs ``sim_bridge`` and ``fcu`` (``python -m``). Every
child ends by itself within CHILD_LIFETIME_S even if a test fails before stopping it, and
every test stops what it started.

Timing: a bare Python child starts in well under 0.5 s here; the start timeouts below leave
room for a loaded machine without making a wrong outcome slow to show.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from sitl import launcher
from sitl.launcher import Child, LaunchError, start_child, stop_child, wait_ready

CHILD_LIFETIME_S = 20  # the longest any child lives on its own
START_TIMEOUT_S = 10.0  # for children that do print ready; see the module docstring
SILENT_TIMEOUT_S = 1.0  # the timeout under test for a child that never gets ready
STOP_GRACE_S = 0.5  # STOP_TIMEOUT_S patched down, to keep the SIGKILL test short

CHILDREN = {
    "ready_child": f"""
        import time
        print("bound 127.0.0.1:14550")
        print("ready")
        time.sleep({CHILD_LIFETIME_S})
    """,
    "failing_child": """
        import sys
        print("starting")
        print("boom: port taken", file=sys.stderr)
        sys.exit(2)
    """,
    "silent_child": f"""
        import time
        time.sleep({CHILD_LIFETIME_S})
    """,
    "stubborn_child": f"""
        import signal, time
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        print("ready")
        time.sleep({CHILD_LIFETIME_S})
    """,
}


@pytest.fixture
def children(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Child]]:
    """The child modules on PYTHONPATH; every child started is killed at the end."""
    for name, source in CHILDREN.items():
        (tmp_path / f"{name}.py").write_text(textwrap.dedent(source))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    started: list[Child] = []
    yield started
    for child in started:
        if child.process.poll() is None:
            child.process.kill()
        child.process.wait(5.0)
        for stream in (child.process.stdout, child.process.stderr):
            if stream is not None:
                stream.close()


def start(children: list[Child], name: str, module: str) -> Child:
    child = start_child(name, module, [])
    children.append(child)
    return child


def test_a_child_that_prints_ready_is_ready_and_its_other_lines_are_kept(
    children: list[Child],
) -> None:
    """Given a child that prints a line and then ``ready``, then wait_ready returns, the line
    is kept (the launcher prints it later) and ``ready`` itself is not."""
    child = start(children, "simulator", "ready_child")
    wait_ready(child, START_TIMEOUT_S)
    assert child.lines == ["bound 127.0.0.1:14550"]
    assert stop_child(child) == -signal.SIGTERM


def test_a_child_that_dies_before_ready_becomes_its_stderr_sentence(
    children: list[Child],
) -> None:
    """Given a child that prints one sentence on stderr and exits 2 (a taken port), then
    wait_ready raises LaunchError with exactly that sentence."""
    child = start(children, "simulator", "failing_child")
    with pytest.raises(LaunchError) as raised:
        wait_ready(child, START_TIMEOUT_S)
    assert str(raised.value) == "boom: port taken"
    assert child.process.returncode == 2


def test_a_child_built_by_hand_that_dies_gives_the_same_sentence() -> None:
    """The same through a Child built from Popen with the launcher's own pumping threads
    (what start_child does, with the script given inline)."""
    script = "import sys; print('boom: port taken', file=sys.stderr); sys.exit(2)"
    process = subprocess.Popen(
        [sys.executable, "-c", script],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    child = Child("FCU", process)
    threading.Thread(target=child.pump, daemon=True).start()
    threading.Thread(target=child.pump_errors, daemon=True).start()
    try:
        with pytest.raises(LaunchError, match=r"^boom: port taken$"):
            wait_ready(child, START_TIMEOUT_S)
    finally:
        process.wait(5.0)
        process.stdout.close()
        process.stderr.close()


def test_a_child_that_exits_silently_is_named_with_its_exit_code() -> None:
    """Without a sentence on stderr, the error names the child and its exit code."""
    child = Child("FCU", subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"]))
    child.process.wait(5.0)
    assert child.error_sentence() == "FCU exited with code 3"


def test_a_child_that_never_gets_ready_times_out(children: list[Child]) -> None:
    """Given a child that stays alive and silent, then wait_ready raises LaunchError naming
    the child and the timeout, after the timeout and not much later (0.5 s is ten polls)."""
    child = start(children, "simulator", "silent_child")
    t0 = time.monotonic()
    with pytest.raises(LaunchError) as raised:
        wait_ready(child, SILENT_TIMEOUT_S)
    waited_s = time.monotonic() - t0
    assert str(raised.value) == f"the simulator was not ready within {SILENT_TIMEOUT_S:g} s"
    assert SILENT_TIMEOUT_S <= waited_s < SILENT_TIMEOUT_S + 0.5
    assert child.process.poll() is None


def test_a_child_that_ignores_sigterm_is_killed_after_the_grace(
    children: list[Child], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Given a child that ignores SIGTERM, then stop_child kills it once STOP_TIMEOUT_S has
    passed: it is gone by SIGKILL within the grace plus 1 s for the kill to land."""
    monkeypatch.setattr(launcher, "STOP_TIMEOUT_S", STOP_GRACE_S)
    child = start(children, "FCU", "stubborn_child")
    wait_ready(child, START_TIMEOUT_S)  # ready is printed after SIGTERM is ignored
    t0 = time.monotonic()
    code = stop_child(child)
    stopped_s = time.monotonic() - t0
    assert code == -signal.SIGKILL
    assert STOP_GRACE_S <= stopped_s < STOP_GRACE_S + 1.0


def test_stopping_a_child_that_already_exited_returns_its_code(children: list[Child]) -> None:
    child = start(children, "simulator", "failing_child")
    child.process.wait(START_TIMEOUT_S)
    assert stop_child(child) == 2
