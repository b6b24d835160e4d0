"""The architecture as the folders and the imports show it, checked on every run.

The layers are contracts in pyproject.toml (``[tool.importlinter]``), checked here with
import-linter's own engine: the tool chain above the processes, the wire layer and the plant
free of FCU, ground-station, log and tool-chain imports, the control laws and guidance free of
any I/O, the ground station sharing only the mission items and the mode layout of the FCU,
and no import cycle between the packages or modules of any folder.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from importlinter import cli

ROOT = Path(__file__).resolve().parents[3]
PACKAGES = ("fcu", "sim_bridge", "gcs", "logs", "sitl")
# A room small enough to read: rotorpy's role folders hold a handful of modules each.
MAX_MODULES_PER_FOLDER = 15


def test_the_import_contracts_hold(capsys: pytest.CaptureFixture[str]) -> None:
    here = Path.cwd()
    os.chdir(ROOT)  # the contracts are read from the project's pyproject.toml
    try:
        code = cli.lint_imports(config_filename=str(ROOT / "pyproject.toml"))
    finally:
        os.chdir(here)
    out = capsys.readouterr().out
    assert code == 0, out[out.find("Broken contracts") :] or out


@pytest.mark.parametrize("package", PACKAGES)
def test_no_folder_holds_more_than_a_room(package: str) -> None:
    for folder in [ROOT / package, *(p for p in (ROOT / package).rglob("*") if p.is_dir())]:
        modules = [
            p.name for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py")
        ]
        assert len(modules) <= MAX_MODULES_PER_FOLDER, (
            f"{folder.relative_to(ROOT)} holds {len(modules)} modules: {sorted(modules)}"
        )
        if modules:
            assert (folder / "__init__.py").exists(), f"{folder.relative_to(ROOT)} is no package"
            doc = (folder / "__init__.py").read_text()
            assert doc.lstrip().startswith('"""'), f"{folder.relative_to(ROOT)} says not its role"
