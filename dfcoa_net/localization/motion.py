"""Odometry motion model for MCL (paper Algorithm 3 ``MotionModel.Noise``; docs/design.md section 6
"MCL"; Thrun, Burgard & Fox, *Probabilistic Robotics*, table 5.6).

Owns the decomposition of an odometry increment into (rot1, trans, rot2) and the sampling of
particle poses through it. Noise ``alphas = (a1, a2, a3, a4)`` in MATLAB's
``odometryMotionModel.Noise`` order: rotation error from rotation, rotation error from
translation, translation error from translation, translation error from rotation. They weight
*variances*: ``var(rot1) = a1*rot1^2 + a2*trans^2``, ``var(trans) = a3*trans^2 +
a4*(rot1^2 + rot2^2)``, ``var(rot2) = a1*rot2^2 + a2*trans^2``.

Two details follow ROS AMCL (whose ``diff`` model MATLAB's MCL descends from): below a small
translation the heading of travel is meaningless, so rot1 is taken as 0 (a turn in place is all
rot2); and rotation noise uses ``min(|rot|, pi - |rot|)`` so driving backwards (rot1 near pi)
is not treated as a half turn.
"""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.geometry import wrap_angle_scalar
from dfcoa_net.localization import kernels


def apply_odometry_increment(pose, odom_prev, odom) -> np.ndarray:
    """``pose`` (3,) moved by the odometry increment ``odom_prev`` -> ``odom`` (both (3,), odom
    frame): the increment is expressed in the robot frame at ``odom_prev`` and composed onto
    ``pose``; the heading is wrapped to (-pi, pi]. Returns a new (3,) array."""
    x, y, th = map(float, pose)
    x0, y0, t0 = map(float, odom_prev)
    x1, y1, t1 = map(float, odom)
    c0, s0 = math.cos(t0), math.sin(t0)
    dx, dy = x1 - x0, y1 - y0
    fx, fy = c0 * dx + s0 * dy, -s0 * dx + c0 * dy  # increment in the robot frame at odom_prev
    c, s = math.cos(th), math.sin(th)
    return np.array([x + c * fx - s * fy, y + s * fx + c * fy, wrap_angle_scalar(th + t1 - t0)])


def odometry_deltas(prev_pose: np.ndarray, pose: np.ndarray,
                    min_translation_m: float = 0.01) -> tuple[float, float, float]:
    """(rot1, trans, rot2) taking odometry ``prev_pose`` to ``pose`` (both (3,) in the odom frame).

    ``min_translation_m`` is AMCL's cut-off under which rot1 = 0.
    """
    x0, y0, t0 = map(float, prev_pose)
    x1, y1, t1 = map(float, pose)
    trans = math.hypot(x1 - x0, y1 - y0)
    rot1 = (wrap_angle_scalar(math.atan2(y1 - y0, x1 - x0) - t0)
            if trans >= min_translation_m else 0.0)
    rot2 = wrap_angle_scalar(t1 - t0 - rot1)
    return rot1, trans, rot2


def odometry_noise_std(rot1: float, trans: float, rot2: float,
                       alphas: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Standard deviations of (rot1, trans, rot2) for one increment (see the module docstring)."""
    a1, a2, a3, a4 = (float(a) for a in alphas)
    r1 = min(abs(rot1), math.pi - abs(rot1))
    r2 = min(abs(rot2), math.pi - abs(rot2))
    sd_rot1 = math.sqrt(a1 * r1 * r1 + a2 * trans * trans)
    sd_trans = math.sqrt(a3 * trans * trans + a4 * (r1 * r1 + r2 * r2))
    sd_rot2 = math.sqrt(a1 * r2 * r2 + a2 * trans * trans)
    return sd_rot1, sd_trans, sd_rot2


def sample_odometry_motion(
    particles: np.ndarray,
    prev_odom: np.ndarray,
    odom: np.ndarray,
    alphas: tuple[float, float, float, float],
    rng: np.random.Generator,
    min_translation_m: float = 0.01,
) -> np.ndarray:
    """Move every particle (n, 3) by a noisy copy of the odometry increment; returns a new array.

    Each particle draws its own (rot1, trans, rot2) and applies them in its own heading, so the
    set spreads the way odometry error spreads.
    """
    particles = np.ascontiguousarray(particles, dtype=float)
    rot1, trans, rot2 = odometry_deltas(prev_odom, odom, min_translation_m)
    sd_rot1, sd_trans, sd_rot2 = odometry_noise_std(rot1, trans, rot2, alphas)
    z = rng.standard_normal((3, particles.shape[0]))
    return kernels.move_particles(particles, z, rot1, trans, rot2, sd_rot1, sd_trans, sd_rot2)
