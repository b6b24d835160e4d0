"""What the FCU measures: the navigation solution's error and the raw sensors.

``navigation`` is the navigation-error model (truth plus a smooth error), ``measurement_noise``
the fix's latency and sampling; ``imu`` the accelerometer and gyro (with their biases),
``rangefinder`` the downward laser, ``vio`` the visual odometry over the ground of a
``texture_profile``, ``sample_schedule`` the capture grid and latency the slow sensors share.

May import ``sim_bridge.common``, ``sim_bridge.plant`` and ``sim_bridge.environment``.
"""
