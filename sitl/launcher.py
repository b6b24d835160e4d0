"""``mars-sitl run``: start the simulator and the FCU as two processes and stop them together.

The simulator starts first (it owns time and waits for the FCU), then the FCU. Each child
prints ``ready`` once its ports are bound; a child that exits before that has printed one
sentence on stderr (a taken port, bad input), which becomes our error. Once both are ready we
print the ports and ``ready``, then wait for Ctrl-C, SIGTERM, the end of ``--duration``
(simulated seconds: the simulator stops itself after that many steps) or a child's death.

When a child dies, the other gets ``SURVIVOR_GRACE_S`` to notice and say so before it is
stopped: the FCU reports a lost simulator CRITICAL to the GCS and in its log, the simulator
reports its stall and stops by itself once the FCU's port is closed. Then we exit non-zero
with one sentence naming the child that died.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

START_TIMEOUT_S = 20.0  # a child that is not bound by then is broken (imports take ~1 s)
STOP_TIMEOUT_S = 5.0  # SIGTERM grace before SIGKILL
# FS_SIM_TIMEOUT (0.5 s) for the FCU, SIM_STALL_MS (1 s) for the simulator, plus load slack
SURVIVOR_GRACE_S = 3.0
_POLL_S = 0.05


class LaunchError(Exception):
    """Starting or running SITL failed; the message is one sentence."""


class StopRequested(BaseException):
    """SIGTERM asked a foreground command to stop. Raised where the main thread is, like
    Ctrl-C's KeyboardInterrupt, so that the same ``finally`` blocks stop the children and let
    their logs close; a BaseException, so that no ``except Exception`` swallows it."""


STOP_EXIT_CODES = {KeyboardInterrupt: 130, StopRequested: 143}  # 128 + SIGINT / SIGTERM


@contextlib.contextmanager
def stop_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`StopRequested`. Once the first SIGINT or
    SIGTERM has started the unwinding, further ones are ignored until the block is left, so
    that stopping the children (bounded by STOP_TIMEOUT_S) is not cut short."""

    def stop(signum: int, frame: object) -> None:
        del frame
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise StopRequested

    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@dataclass(slots=True)
class Child:
    """A child process and the lines it printed."""

    name: str
    process: subprocess.Popen[str]
    lines: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    ready: threading.Event = field(default_factory=threading.Event)
    echo: bool = False
    pumps: list[threading.Thread] = field(default_factory=list)

    def drain(self, timeout_s: float = 2.0) -> None:
        """Wait until the child's output is read to the end (it has exited)."""
        for pump in self.pumps:
            pump.join(timeout_s)

    def pump(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            line = line.rstrip("\n")
            if line == "ready":
                self.ready.set()
                continue
            self.lines.append(line)
            if self.echo:
                print(line, flush=True)

    def pump_errors(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.errors.append(line.rstrip("\n"))
            if self.echo:
                print(line.rstrip("\n"), file=sys.stderr, flush=True)

    def killed_by(self) -> str | None:
        """``killed by SIGKILL`` when a signal ended the child, else None."""
        code = self.process.returncode
        if code is None or code >= 0:
            return None
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"

    def error_sentence(self) -> str:
        """The signal that killed the child, else its last stderr line (its one sentence),
        else its exit code."""
        killed = self.killed_by()
        if killed is not None:
            return f"the {self.name} was {killed}"
        for line in reversed(self.errors):
            if line.strip():
                return line.strip()
        return f"{self.name} exited with code {self.process.returncode}"


def start_child(name: str, module: str, args: Sequence[str]) -> Child:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    process = subprocess.Popen(
        [sys.executable, "-m", module, *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    child = Child(name, process)
    for target in (child.pump, child.pump_errors):
        thread = threading.Thread(target=target, daemon=True)
        thread.start()
        child.pumps.append(thread)
    return child


def wait_ready(child: Child, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not child.ready.wait(_POLL_S):
        if child.process.poll() is not None:
            child.drain()  # its last sentence may still be in the pipe
            raise LaunchError(child.error_sentence())
        if time.monotonic() > deadline:
            raise LaunchError(f"the {child.name} was not ready within {timeout_s:g} s")


def stop_child(child: Child) -> int | None:
    process = child.process
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            try:
                process.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                return None  # unkillable (stuck in the kernel): nothing more we can do
    return process.returncode


@contextlib.contextmanager
def sitl_children(
    sim_args: Sequence[str], fcu_args: Sequence[str]
) -> Iterator[tuple[Child, Child]]:
    """Start the simulator, then the FCU, each ready; stop both (FCU first) on leaving."""
    children: list[Child] = []
    try:
        sim = start_child("simulator", "sim_bridge", sim_args)
        children.append(sim)
        wait_ready(sim, START_TIMEOUT_S)
        fcu = start_child("FCU", "fcu", fcu_args)
        children.append(fcu)
        wait_ready(fcu, START_TIMEOUT_S)
        yield sim, fcu
    finally:
        stop_children(reversed(children))


def stop_children(children: Iterable[Child]) -> None:
    """SIGTERM every child at once, then wait for each: one that stops first must not see the
    other fall silent (the simulator would report a dead FCU while the FCU closes its log)."""
    children = list(children)
    for child in children:
        if child.process.poll() is None:
            child.process.send_signal(signal.SIGTERM)
    for child in children:
        stop_child(child)


def death_sentence(sim: Child, fcu: Child) -> str | None:
    """Why SITL stopped by itself: None while both children run (or the simulator finished
    its ``--duration`` with exit code 0), else one sentence."""
    for child, ended in (
        (sim, sim.process.poll() is not None and sim.process.returncode != 0),
        (fcu, fcu.process.poll() is not None),
    ):
        if ended:
            child.drain()
            return f"the {child.name} died: {child.killed_by() or child.error_sentence()}"
    return None


def let_survivor_finish(sim: Child, fcu: Child, grace_s: float = SURVIVOR_GRACE_S) -> None:
    """After a child's death, give the other ``grace_s`` to report it (or exit by itself)."""
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline:
        if sim.process.poll() is not None and fcu.process.poll() is not None:
            return
        time.sleep(_POLL_S)


def run_sitl(sim_args: Sequence[str], fcu_args: Sequence[str], banner: str) -> int:
    """Run both children until a stop condition; returns the exit code for ``mars-sitl``."""
    stop_requested = False

    def request_stop(signum: int, frame: object) -> None:
        del signum, frame
        nonlocal stop_requested
        stop_requested = True

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with sitl_children(sim_args, fcu_args) as (sim, fcu):
            for child in (sim, fcu):
                for line in child.lines:
                    print(line, flush=True)
                child.echo = True
            print(banner, flush=True)
            print("ready", flush=True)
            while not stop_requested:
                death = death_sentence(sim, fcu)
                if death is not None:
                    let_survivor_finish(sim, fcu)
                    raise LaunchError(death)
                if sim.process.poll() is not None:
                    return 0  # --duration reached: the simulator finished its steps
                time.sleep(_POLL_S)
            return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
