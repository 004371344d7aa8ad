"""Shared plane geometry: angle wrapping and exact unicycle (arc) integration.

One home for the geometry that the world, the virtual leader and the agents all use (paper
Eq. 1-2 integrated exactly over a tick; docs/design.md sections 4-6), so truth, odometry, the
VL and every prediction move a pose the same way. Pure numpy and math; imports nothing else of
the project.

Conventions: SI units, angles CCW from +x wrapped to (-pi, pi]; poses ``(..., 3)``
``[x, y, theta]``, twists ``(..., 2)`` ``[v, omega]``.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(a):
    """Wrap to (-pi, pi]. Works on scalars and arrays."""
    if isinstance(a, (float, int)):
        # one number (np.float64 is a float): Python's float % is np.mod's floor modulo, the
        # same operations at a fraction of numpy's per-call cost
        w = (a + math.pi) % (2.0 * math.pi) - math.pi
        return math.pi if w == -math.pi else float(w)
    w = np.mod(np.asarray(a, dtype=float) + np.pi, 2 * np.pi) - np.pi
    w = np.where(w == -np.pi, np.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def wrap_angle_scalar(a: float) -> float:
    """``wrap_angle`` for one float, at math-module speed (for per-step scalar code)."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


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
