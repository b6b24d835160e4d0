"""The vehicle: its parameter table, its dynamics, its actuators.

``vehicle`` is the parameter table (Mars gravity and air density among them); ``dynamics``
model (1) integrated by RK4 with ground contact; ``actuators`` the simulator side of the
coaxial mixer. The vehicle state and the attitude kinematics every package uses are in
``sim_bridge.common``.

May import ``sim_bridge.common`` only. Start with ``dynamics``.
"""
