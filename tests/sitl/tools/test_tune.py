"""``benchmarks/tune.py --quick``: one command sweeps, tables, plots and states margins."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from sitl_harness import run_study

TUNE_TIMEOUT_S = 150.0  # the quick sweep is 3 candidates of 3 s flights: seconds on 2 cores

pytestmark = pytest.mark.timeout(200)


def test_quick_tuning_writes_the_trade_off_the_choice_and_the_margins(tmp_path: Path) -> None:
    out = tmp_path / "tune"
    done = run_study("tune.py", out, TUNE_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    report = (out / "tuning.md").read_text(encoding="utf-8")
    png = (out / "tuning.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
    assert report in done.stdout
    rows = [line for line in report.splitlines() if re.match(r"\| (feso|ladrc|pid_tuned) ", line)]
    candidates = [r for r in rows if r.endswith("| yes |") or r.endswith("| no |")]
    assert len(candidates) == 3, report  # feso, ladrc on its poles, pid_tuned
    # every figure of every candidate is a number of mm (or says the flight diverged)
    for row in candidates:
        cells = row.strip("|").split("|")
        assert re.fullmatch(r" \d+\.\d\d \(\S+; \S+\) ", cells[1]), row
    # pid_tuned is the yardstick of the cost: exactly 1
    assert any(
        re.match(r"\| pid_tuned x1 att 8( \*\*chosen\*\*)? \|", r) and "| 1 |" in r
        for r in candidates
    ), report
    margins = [line for line in report.splitlines() if " ms | " in line]
    assert margins, report
    for line in margins:
        m = re.search(r"\| (\d+) ms \| (\d\.\d\d)-(\d\.\d\d) x nominal", line)
        assert m, line
        low, high = float(m.group(2)), float(m.group(3))
        # the bisection starts from the nominal plant, which every chosen design flies; a range
        # that is only the nominal point means the search found no tolerated model error
        assert low <= 1.0 <= high, line
        assert low < 1.0 or high > 1.0, line
