"""The FCU's MAVLink services: one module per protocol the ground stations use.

This room is part of the FCU's one MAVLink module (with ``fcu.fcu_node``, which keeps the
links, the run loop, the lockstep step and the routing): each service claims the message types
it handles and does its wall-clock duties through one shape, ``base.Service``, and reaches the
node only through ``base.NodeContext``. The node registers them in one place
(``FcuNode.__init__``); a new protocol is a new module here and one line there.

``commands`` (COMMAND_LONG/COMMAND_INT), ``missions`` (the mission protocol, MISSION_CURRENT),
``parameters`` (PARAM_*), ``signing`` (SETUP_SIGNING, rejected frames), ``heartbeat``,
``telemetry`` (the streams, SYS_STATUS on change) and ``failsafes`` (simulator, GCS, log lost).

May import the FCU's cores (``fcu.commander``, ``fcu.fcu_params``, ``fcu.control``,
``fcu.mission``, ``fcu.telemetry``), ``sim_bridge`` and the MAVLink dialect; never
``fcu.fcu_node`` or ``fcu.app``. Start with ``base``, then ``commands``.
"""
