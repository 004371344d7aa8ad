"""The world server: its pure simulation core and its process shell (docs/design.md sections 3-4).

Core modules (no I/O, no Zenoh, randomness only from a passed-in ``np.random.Generator``):
``kinematics`` (diff-drive, paper Eq. 1-2), ``lidar`` (vectorised 2-D LiDAR over the map and the
other robots), ``odometry`` (noisy wheel encoders), ``commands`` (command hold and braking),
``sim`` (``WorldSim``: disturbances, collisions, sensor and truth frames). The shell is
``process``.
"""
