"""The ``run`` metadata record of a log: what is needed to reproduce the run (LOGGING.md)."""

from __future__ import annotations

import hashlib
import subprocess
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from logs import topics

_REPO = Path(__file__).resolve().parents[1]


def package_version() -> str:
    try:
        return version("mars-sitl")
    except PackageNotFoundError:
        return "unknown"


def git_revision() -> str:
    """The checkout's commit (with ``-dirty`` when it has changes), or ``unknown``."""
    try:
        rev = subprocess.run(
            ["git", "-C", str(_REPO), "describe", "--always", "--dirty", "--abbrev=40"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev or "unknown"


def config_hash(config: Mapping[str, str]) -> str:
    """SHA-256 of the configuration (sorted ``key=value`` lines): equal configs, equal hash."""
    text = "\n".join(f"{key}={config[key]}" for key in sorted(config))
    return hashlib.sha256(text.encode()).hexdigest()


def run_metadata(config: Mapping[str, str]) -> dict[str, str]:
    """The ``run`` record: the configuration plus epoch, version, revision and config hash."""
    return {
        **{key: str(value) for key, value in config.items()},
        "log_epoch_ns": str(topics.LOG_EPOCH_NS),
        "time_base": "log_time = log_epoch_ns + simulated time",
        "version": package_version(),
        "git_revision": git_revision(),
        "config_hash": config_hash(config),
    }
