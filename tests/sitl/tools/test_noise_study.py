"""``benchmarks/noise_study.py --quick``: one command gives the table and the plot."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from sitl_harness import run_study

STUDY_TIMEOUT_S = 120.0  # the quick subset is 8 flights of 2.5 s: a few seconds on 2 cores

pytestmark = pytest.mark.timeout(180)


def test_quick_study_writes_a_finite_table_and_a_plot(tmp_path: Path) -> None:
    out = tmp_path / "study"
    done = run_study("noise_study.py", out, STUDY_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    table = (out / "noise_study.md").read_text(encoding="utf-8")
    png = (out / "noise_study.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
    assert table in done.stdout
    for scenario in ("hover", "figure8"):
        assert f"### {scenario}" in table
    cells = re.findall(r"\| ([^|]+ / [^|]+) ", table)
    assert len(cells) == 8  # 2 scenarios x 2 controllers x 2 noise cases
    for cell in cells:
        m = re.fullmatch(r"([-+.e\d]+) / ([-+.e\d]+) \(([-+.e\d]+)\)( ✗)?", cell.strip())
        assert m, cell
        assert all(math.isfinite(float(v)) for v in m.groups()[:3]), cell
    assert "Largest usable white position noise" in table
