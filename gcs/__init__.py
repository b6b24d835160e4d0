"""Ground-station library of mars-sitl (MAVLink client side)."""
