"""Simulated wheel encoders and the drifting odometry pose they integrate (docs/design.md
section 4).

Owns ``WheelOdometry``: per robot, the true wheel increments of a tick get Gaussian encoder noise
(``OdometryConfig``: std = wheel_noise_frac * |dphi| + wheel_noise_abs_rad, per wheel), go back
through paper Eq. (2) and are integrated with the same exact arc as the ground truth
(``world.kinematics``). The odometry pose starts at the true initial pose and drifts from there; it
is what an agent's MCL motion model consumes (docs/design.md section 6). Measured wheel speeds are
the noisy increments divided by dt, ordered [left, right] like ``SensorFrame.wheel_speeds_radps``.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import OdometryConfig, RobotConfig
from dfcoa_net.geometry import compose_increment


class WheelOdometry:
    """Odometry of N robots. ``poses`` (N, 3) and ``wheel_speeds_radps`` (N, 2) are the latest
    readings; ``update`` advances them by one tick of true wheel motion."""

    def __init__(
        self, robot: RobotConfig, odom: OdometryConfig, initial_poses: np.ndarray
    ) -> None:
        self.robot = robot
        self.odom = odom
        self.poses = np.array(initial_poses, dtype=float).reshape(-1, 3)
        self.wheel_speeds_radps = np.zeros((len(self.poses), 2))

    def update(
        self,
        true_wheel_radps: np.ndarray,
        dt_s: float,
        rng: np.random.Generator,
        moving: np.ndarray | None = None,
    ) -> None:
        """Integrate one tick in which the wheels really turned at ``true_wheel_radps`` (N, 2).

        Robots with ``moving[i]`` False (dead ones) keep their odometry pose and read zero wheel
        speed; the others get encoder noise even at rest, as the ``wheel_noise_abs_rad`` term
        says. Noise is drawn for every robot so the random stream is independent of ``moving``.
        """
        true_dphi = np.asarray(true_wheel_radps, dtype=float).reshape(-1, 2) * dt_s
        std = self.odom.wheel_noise_frac * np.abs(true_dphi) + self.odom.wheel_noise_abs_rad
        dphi = true_dphi + std * rng.standard_normal(true_dphi.shape)
        if self.odom.slip_frac > 0:  # drawn only when asked: the ideal stream stays as it was
            dphi = dphi * (1.0 + self.odom.slip_frac * np.abs(rng.standard_normal(dphi.shape)))
        if moving is not None:
            dphi[~np.asarray(moving, dtype=bool)] = 0.0
        # the odometry integrates with its own idea of the robot (systematic errors)
        r = self.robot.wheel_radius_m * (1.0 + self.odom.wheel_radius_error_frac)
        b = self.robot.track_width_m * (1.0 + self.odom.track_width_error_frac)
        # Eq. (2) on increments: path length and heading change of the tick.
        ds_m = 0.5 * r * (dphi[:, 1] + dphi[:, 0])
        dtheta_rad = r / b * (dphi[:, 1] - dphi[:, 0])
        self.poses = compose_increment(self.poses, ds_m, dtheta_rad)
        self.wheel_speeds_radps = dphi / dt_s
