"""The tool chain: ``mars-sitl run | fly | simulate | sweep | bench``.

It starts and drives whole flights and so stands above the process packages: ``cli`` is the
command line, ``launcher`` starts and stops the two SITL processes, ``simulation`` is the
in-process runner (plant and controller in one loop), ``fly_report`` the report of a flight
from its log, ``trajectory_files`` the trajectory file format and the bundled trajectories
(``trajectories/``), ``sweep`` the Monte Carlo campaigns, ``bench`` the benchmark.

May import every package; none imports it. Start with ``cli``.
"""
