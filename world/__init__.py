"""World-server: pure simulation core (kinematics, collisions, LiDAR, odometry) and, later, its Zenoh shell."""
