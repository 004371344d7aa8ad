"""Differential-drive kinematics of the simulated UGVs (paper Eq. 1-2; docs/design.md section 4).

Owns the conversion between body twists (v, omega) and wheel speeds, the wheel-speed limit, and
``drive``: a command through the wheels to the pose of the next tick. Everything is vectorised
over N robots and pure (no state, no randomness). The exact integration of a twist lives in
``dfcoa_net.geometry``, shared with the leader and the agents, so truth, odometry and every
prediction integrate motion the same way.

Paper Eq. (2), with b = ``track_width_m`` (the paper calls it d) and r = ``wheel_radius_m``::

    v = r/2 (phi_R + phi_L),   omega = r/b (phi_R - phi_L)

and its inverse phi_R,L = (v +- omega b/2) / r. Eq. (1) is the same map composed with the
rotation by theta. The paper's sentence "if phi_L > phi_R the vehicle turns left" contradicts its
own Eq. (2) under REP-103 (omega > 0 is counter-clockwise, i.e. left); the equations win here.

Wheel arrays are ordered ``[..., 0] = left, [..., 1] = right``, the order of
``SensorFrame.wheel_speeds_radps``.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import RobotConfig
from dfcoa_net.geometry import integrate_unicycle


def twist_to_wheels(v_mps: np.ndarray, w_radps: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Inverse of Eq. (2): (v, omega) -> wheel speeds (..., 2) [left, right] in rad/s."""
    v = np.asarray(v_mps, dtype=float)
    w = np.asarray(w_radps, dtype=float)
    half_track_m = 0.5 * robot.track_width_m
    left = (v - w * half_track_m) / robot.wheel_radius_m
    right = (v + w * half_track_m) / robot.wheel_radius_m
    return np.stack([left, right], axis=-1)


def wheels_to_twist(wheels_radps: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Eq. (2): wheel speeds (..., 2) [left, right] -> twists (..., 2) [v, omega]."""
    wheels = np.asarray(wheels_radps, dtype=float)
    left, right = wheels[..., 0], wheels[..., 1]
    v = 0.5 * robot.wheel_radius_m * (right + left)
    w = robot.wheel_radius_m / robot.track_width_m * (right - left)
    return np.stack([v, w], axis=-1)


def saturate_wheels(wheels_radps: np.ndarray, max_wheel_speed_radps: float) -> np.ndarray:
    """Scale each robot's two wheel speeds down *together* until the faster one is at the limit.

    Why together: clipping each wheel on its own changes the ratio phi_R/phi_L and therefore the
    curvature omega/v, so a saturated robot would leave the arc its controller asked for (a
    tight avoidance turn would open up and cut into the obstacle). A common factor keeps the
    commanded path geometry and only slows the motion along it.
    """
    wheels = np.asarray(wheels_radps, dtype=float)
    peak = np.max(np.abs(wheels), axis=-1, keepdims=True)
    scale = np.minimum(1.0, max_wheel_speed_radps / np.maximum(peak, 1e-300))
    return wheels * scale


def drive(
    poses: np.ndarray, cmds: np.ndarray, robot: RobotConfig, dt_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commanded twists (N, 2) -> (new poses (N, 3), applied twists (N, 2), wheels (N, 2)).

    The command goes through the wheels (inverse Eq. 2), the wheel limit and back through
    Eq. (2), so the applied twist is what the motors can actually deliver.
    """
    cmds = np.asarray(cmds, dtype=float)
    wheels = saturate_wheels(
        twist_to_wheels(cmds[..., 0], cmds[..., 1], robot), robot.max_wheel_speed_radps
    )
    applied = wheels_to_twist(wheels, robot)
    return integrate_unicycle(poses, applied, dt_s), applied, wheels
