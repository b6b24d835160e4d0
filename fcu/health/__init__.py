"""The FCU's health cores: failure injection (MAV_CMD_INJECT_FAILURE). A pure core, no I/O.

``failure_injection`` keeps the failures in force (PX4's unit / type / instance semantics,
gated by SYS_FAILURE_EN) and applies them to the decoded sensor samples on their way to the
estimator. The command service (``fcu.services.commands``) answers the command from it.

May import ``numpy`` and the standard library; nothing that talks to a socket, a file or a
log, and not the MAVLink dialect (pyproject.toml's import-linter contract): the MAVLink
numbers it needs are declared here and checked against pymavlink by the tests.
"""
