"""OFFBOARD mode: setpoints streamed by an external planner, and the signal they give.

``setpoints`` decodes and validates the setpoint messages into the flight frame; ``signal``
is the proof of life (wall clock), the counters and the offboard-loss fallback. The reference
that is flown is ``fcu.guidance.setpoint_follower``'s, run by the navigator's offboard task
(``fcu.mission.offboard_task``). Pure cores: the FCU's MAVLink service (``fcu.services.offboard``)
feeds them decoded messages. May import ``fcu.guidance``, ``fcu.mission`` and
``sim_bridge.common``, and the MAVLink dialect's enums as vocabulary.
"""
