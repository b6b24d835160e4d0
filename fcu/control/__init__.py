"""The control laws: pure cores, no I/O.

Differential flatness (``flatness``) turns model (1) into a chain of integrators; the finite-time
extended state observer (``observer``) estimates the lumped disturbance, on the position alone
or aided by the IMU and the velocity fix (``flat_estimators``); backstepping with a
sliding-mode term (``backstepping``) tracks the reference; ``flat_controller`` puts them
together with their gains (``flat_gains``). The PID baseline (``pid``), the thrust prefilter,
the FCU side of the coaxial mixer (``mixer``) and the per-step loop (``loop``) that the FCU
process and the in-process runner both call live here too. Every controller has one call shape
(``control_types.Controller``); ``controllers`` names them.

May import: ``fcu.guidance`` (the reference it tracks), ``sim_bridge.plant`` and
``sim_bridge.common``. Never sockets, MAVLink, files or logs. Start with ``flat_controller``.
"""
