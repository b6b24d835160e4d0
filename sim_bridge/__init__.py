"""Plant-simulator side of mars-sitl: vehicle model, Mars atmosphere and gusts, sensor models.

This package also holds the definitions both processes share (parameter tables, vehicle
description, linear-system helpers); the flight stack imports them, never the other way round.
"""
