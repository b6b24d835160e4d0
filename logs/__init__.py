"""MCAP telemetry recording and reading for mars-sitl."""
