"""What a ground station needs to read the FCU's own telemetry: its names and masks.

The FCU writes these (fcu.telemetry.messages) and the ground station reads them (gcs.monitor,
gcs.fly); they are part of the wire, so both import them from here.
"""

# DEBUG_FLOAT_ARRAY carrying the FESO's lumped-disturbance estimate (NED, m/s^2)
FESO_DEBUG_NAME = "FESO_DIST"
FESO_DEBUG_ARRAY_ID = 1
# POSITION_TARGET_LOCAL_NED: a flat reference defines position, velocity, acceleration and
# yaw, so no field is marked ignored
TYPE_MASK_ALL_VALID = 0
