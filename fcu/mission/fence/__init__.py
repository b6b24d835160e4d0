"""Geofence and rally points: what keeps the vehicle over its surveyed airfield.

``geometry`` is plane geometry on east/north metres (points in polygons, distances to edges,
self-crossing polygons), with no MAVLink at all; ``fence_items`` turns the mission protocol's
FENCE and RALLY items into :class:`fence_items.Fence` and rally points and validates them with
the precise ``MAV_MISSION_RESULT``; ``fence_params`` is the GF_* parameter table; ``checks``
decides whether a point or a mission stays inside the fence (PX4's semantics); ``monitor``
watches the flight for breaches. Pure cores: simulated time, no I/O.
"""
