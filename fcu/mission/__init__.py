"""What the vehicle is asked to do and how it decides: missions, modes, the commander.

``items`` are the mission items (the MISSION_ITEM_INT mirror) and their validator, which the
ground station shares on purpose to refuse a bad file before upload; ``protocol`` the
mission-protocol state machine; ``navigator`` runs the flight mode of the moment, with
``executor`` for missions and ``flight_tasks`` for the references of take-off, hold, go-to and
landing (``orbit`` adds turns in place and circles); the ``fence`` room holds the geofence and
rally points; ``flight_modes`` is the PX4 mode layout, which the ground station shares too;
``landing_detector`` and ``failsafe`` watch the flight and the links; ``nav_params`` is their
parameter table. (The commander, which answers commands with these, is the FCU's own:
``fcu.commander``.)

May import ``fcu.guidance`` and ``sim_bridge.common``, and the MAVLink dialect's enums (command
ids, frames, results) as vocabulary; no sockets and no link: the FCU's node feeds these cores
decoded messages. Start with ``navigator``.
"""
