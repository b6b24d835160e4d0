"""What the FCU says about itself: MAVLink telemetry and the onboard MCAP log.

``messages`` builds each telemetry message from a snapshot of the FCU; ``streams`` schedules
them at their rates (SET_MESSAGE_INTERVAL); ``flight_log`` writes the FCU's topics to the run's
MCAP file through ``logs``; ``log_records`` turns the per-step records into their JSON form.

May import ``fcu.control``, ``fcu.guidance``, ``fcu.mission``, ``logs`` and ``sim_bridge``.
Start with ``flight_log``.
"""
