"""Suite-wide settings, and the folders of the suite.

The tests are grouped by what they need: ``unit/`` runs in this process (the fast group:
``python -m pytest tests/unit``; by role: control, mission, simulator, sweep, wire, logs),
``sitl/`` starts real processes (``flight/``: SITL flown and probed; ``tools/``: the command
lines), ``interop/`` drives stock clients (MAVSDK, MAVProxy) as processes, ``hostile/``
attacks a flying vehicle with generated input and through lossy links. The support modules
(``sitl_harness``, ``fake_vehicle``, ``lossy_link``, ``numeric_fingerprint``) sit beside this
file; a few tests reuse the helpers of another group's module (``from test_sitl_e2e import``),
so this folder and every group's folder are importable.

Property tests draw the same examples on every machine and in every run (derandomize, no
example database in the working folder that concurrent runs would share), so that a failure
seen on one machine is seen on another. Tests that want more exploration say so themselves.
"""

import sys
from pathlib import Path

from hypothesis import settings

_HERE = Path(__file__).resolve().parent
for _folder in (_HERE, *sorted(p.parent for p in _HERE.glob("*/**/test_*.py"))):
    if str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))

settings.register_profile("reproducible", derandomize=True, database=None)
settings.load_profile("reproducible")
