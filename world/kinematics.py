"""Differential-drive kinematics of the simulated UGVs (paper Eq. 1-2; DESIGN.md section 4).

Owns the conversion between body twists (v, omega) and wheel speeds, the wheel-speed limit, and
the exact integration of a constant twist over one tick. Everything is vectorised over N robots
and pure (no state, no randomness); the world server (``world.sim``) and the odometry model
(``world.odometry``) both use it, so truth and odometry integrate motion the same way.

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
from dfcoa_net.state import wrap_angle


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


def integrate_unicycle(poses: np.ndarray, twists: np.ndarray, dt_s: float) -> np.ndarray:
    """Exact pose after holding twist (v, omega) for ``dt_s``: poses (N, 3), twists (N, 2).

    One robot works too: pose (3,) and twist (2,) give a (3,) pose.

    A constant twist drives a circular arc; its chord has length
    ``v dt * sin(dtheta/2) / (dtheta/2)`` and points along ``theta + dtheta/2``. Written with
    ``np.sinc`` this has no branch and no loss of precision at omega -> 0 (the straight-line
    limit), unlike the textbook ``v/omega (sin(theta + omega dt) - sin theta)`` form.
    """
    poses = np.asarray(poses, dtype=float)
    twists = np.asarray(twists, dtype=float)
    ds_m = twists[..., 0] * dt_s
    dtheta_rad = twists[..., 1] * dt_s
    return compose_increment(poses, ds_m, dtheta_rad)


def arc_poses(pose: np.ndarray, twist: np.ndarray, durations_s: np.ndarray) -> np.ndarray:
    """Poses (T, 3) reached from one pose (3,) by holding one twist (2,) for each of the
    durations (T,): ``integrate_unicycle`` over an array of durations, e.g. to predict a
    trajectory over a horizon."""
    pose = np.asarray(pose, dtype=float).reshape(1, 3)
    v, w = (float(c) for c in np.asarray(twist, dtype=float).reshape(2))
    t = np.asarray(durations_s, dtype=float).reshape(-1)
    return compose_increment(pose, v * t, w * t)


def compose_increment(poses: np.ndarray, ds_m: np.ndarray, dtheta_rad: np.ndarray) -> np.ndarray:
    """Apply an arc increment (path length ``ds_m``, heading change ``dtheta_rad``) to poses."""
    theta = poses[..., 2]
    # np.sinc(x) = sin(pi x)/(pi x), so sinc(dtheta / 2pi) = sin(dtheta/2) / (dtheta/2).
    chord_m = ds_m * np.sinc(dtheta_rad / (2.0 * np.pi))
    heading_mid = theta + 0.5 * dtheta_rad
    out = np.empty(np.broadcast_shapes(poses.shape, np.shape(chord_m) + (3,)), dtype=float)
    out[..., 0] = poses[..., 0] + chord_m * np.cos(heading_mid)
    out[..., 1] = poses[..., 1] + chord_m * np.sin(heading_mid)
    out[..., 2] = wrap_angle(theta + dtheta_rad)
    return out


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
