"""What the FCU measures: the navigation solution's error and the IMU.

``navigation`` is the navigation-error model (truth plus a smooth error); ``imu`` the
accelerometer and gyro.

May import ``sim_bridge.common``, ``sim_bridge.plant`` and ``sim_bridge.environment``.
"""
