"""Frame conventions and the conversions between them.

The cores use the paper's z-up frames (world ENU, body FLU); MAVLink uses NED / FRD. Every
conversion between the two lives here and nowhere else.
"""

from __future__ import annotations

from sim_bridge.state import Vec3


def flu_to_frd(v_flu: Vec3) -> Vec3:
    """Body vector FLU (forward, left, up) to FRD (forward, right, down)."""
    return (v_flu[0], -v_flu[1], -v_flu[2])


def frd_to_flu(v_frd: Vec3) -> Vec3:
    """Body vector FRD to FLU (the map is its own inverse)."""
    return (v_frd[0], -v_frd[1], -v_frd[2])


def enu_to_ned(v_enu: Vec3) -> Vec3:
    """World vector ENU (east, north, up) to NED (north, east, down)."""
    return (v_enu[1], v_enu[0], -v_enu[2])


def ned_to_enu(v_ned: Vec3) -> Vec3:
    """World vector NED to ENU (the map is its own inverse)."""
    return (v_ned[1], v_ned[0], -v_ned[2])
