"""References and the trajectories that make them: pure cores, no I/O.

``reference`` is the flat reference (position and its derivatives, yaw) every controller
tracks; ``base`` the trajectory protocol and smooth steps; ``figure8`` the benchmark
figure-eight of the paper; ``waypoints`` and ``hermite`` the waypoint trajectories. Trajectory
files are read at the edge, by the tool chain (``sitl.trajectory_files``).

May import ``sim_bridge.common`` only. Never sockets, MAVLink, files or logs. Start with
``reference``.
"""
