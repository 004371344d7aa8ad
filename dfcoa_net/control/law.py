"""The corrected virtual-leader formation control law (paper Eq. 15-28; docs/design.md section 6).

Owns the error coordinates, the feedback-linearising law and its saturation. The paper's
Eq. (26)-(27) are garbled; this module implements the derivation from Eq. (20)-(24):

* tracking point P = (x_f + d cos theta_f, y_f + d sin theta_f)   (Eq. 15, d = tracking offset)
* l = R(-theta_l) (P - p_l), delta = theta_f - theta_l             (Eq. 20-21, 28)
* l_dot_x = v_f cos delta - d w_f sin delta - v_l + w_l l_y
  l_dot_y = v_f sin delta + d w_f cos delta - w_l l_x              (Eq. 22-24)
* e = l* - l with l* = s_i + (d, 0): the slot is for the robot's centre at heading theta_l, so
  the tracking point's reference sits d further along the VL's x axis. The paper takes
  l* = s_i (``ControllerConfig.law = "paper"``): its tracking point converges onto the slot and
  the robot's centre stays d behind it, which is what its Table 5 FCE measures.
* Imposing e_dot = -l_dot = (-k1 e_x, -k2 e_y):
  A = k1 e_x + v_l - w_l l_y,  B = k2 e_y + w_l l_x,
  v_f = A cos delta + B sin delta,  w_f = (B cos delta - A sin delta) / d.
* V = (e_x^2 + e_y^2) / 2 then has V_dot = -k1 e_x^2 - k2 e_y^2 (before saturation).

Saturation (``saturate``): reverse is clipped to 0 unless ``allow_reverse`` (the robot then waits
for its slot, turning as the law asks); then v and w are scaled by one common factor so both fit
their limits. A common factor keeps the ratio v / (d w), i.e. the direction in which the tracking
point moves and the turning direction, and only slows the motion down.

The errors (e_x, e_y) are expressed in the VL frame, unlike Algorithm 2's map-frame difference;
the two differ by the rotation R(theta_l) only, so |e| is the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dfcoa_net.config import ControllerConfig


@dataclass(frozen=True)
class LawOutput:
    """One agent's law result: saturated (v, w), the VL-frame errors, and the raw command."""

    v: float
    w: float
    e_x: float
    e_y: float
    v_raw: float
    w_raw: float

    @property
    def saturated(self) -> bool:
        return self.v != self.v_raw or self.w != self.w_raw


def tracking_point(pose: np.ndarray, d_m: float) -> np.ndarray:
    """P = (x + d cos theta, y + d sin theta) for (3,) or (N, 3) poses (Eq. 15)."""
    pose = np.asarray(pose, dtype=float)
    th = pose[..., 2]
    return np.stack([pose[..., 0] + d_m * np.cos(th), pose[..., 1] + d_m * np.sin(th)], axis=-1)


def relative_position(pose: np.ndarray, vl_pose: np.ndarray, d_m: float) -> np.ndarray:
    """l = R(-theta_l) (P - p_l): the tracking point in the VL frame (Eq. 20-21)."""
    vl_pose = np.asarray(vl_pose, dtype=float)
    dp = tracking_point(pose, d_m) - vl_pose[..., :2]
    c, s = np.cos(vl_pose[..., 2]), np.sin(vl_pose[..., 2])
    return np.stack([c * dp[..., 0] + s * dp[..., 1], -s * dp[..., 0] + c * dp[..., 1]], axis=-1)


def l_dot(pose, vl_pose, twist, vl_twist, d_m: float) -> np.ndarray:
    """Closed-form l_dot (Eq. 22-24) for follower twist (v_f, w_f) and leader twist (v_l, w_l)."""
    pose, vl_pose = np.asarray(pose, dtype=float), np.asarray(vl_pose, dtype=float)
    l = relative_position(pose, vl_pose, d_m)
    delta = pose[..., 2] - vl_pose[..., 2]
    v_f, w_f = twist[..., 0], twist[..., 1]
    v_l, w_l = vl_twist[..., 0], vl_twist[..., 1]
    cd, sd = np.cos(delta), np.sin(delta)
    lx_dot = v_f * cd - d_m * w_f * sd - v_l + w_l * l[..., 1]
    ly_dot = v_f * sd + d_m * w_f * cd - w_l * l[..., 0]
    return np.stack([lx_dot, ly_dot], axis=-1)


def lyapunov(e) -> float | np.ndarray:
    """V = (e_x^2 + e_y^2) / 2 for (2,) or (N, 2) errors."""
    e = np.asarray(e, dtype=float)
    v = 0.5 * (e[..., 0] ** 2 + e[..., 1] ** 2)
    return float(v) if np.ndim(v) == 0 else v


def saturate(v: float, w: float, cfg: ControllerConfig) -> tuple[float, float]:
    """Clip reverse (unless allowed), then scale (v, w) by one factor into their limits.

    A common factor keeps the turning direction and the direction of the tracking point's
    motion. Plain floats (no numpy overhead: it runs on the per-tick single-agent path).
    """
    if not cfg.allow_reverse and v < 0.0:
        v = 0.0
    scale = 1.0
    if abs(v) > cfg.max_speed_mps:
        scale = cfg.max_speed_mps / abs(v)
    if abs(w) * scale > cfg.max_angular_speed_radps:
        scale = cfg.max_angular_speed_radps / abs(w)
    if scale == 1.0:
        return v, w
    return v * scale, w * scale


def _raw(x, y, th, xl, yl, thl, v_l, w_l, sx, sy, cfg: ControllerConfig):
    """The unsaturated law on plain floats (the per-tick single-agent path)."""
    d = cfg.tracking_offset_m
    cl, sl = math.cos(thl), math.sin(thl)
    px, py = x + d * math.cos(th) - xl, y + d * math.sin(th) - yl
    lx, ly = cl * px + sl * py, -sl * px + cl * py
    e_x, e_y = sx + (d if cfg.law == "corrected" else 0.0) - lx, sy - ly
    a = cfg.k1 * e_x + v_l - w_l * ly
    b = cfg.k2 * e_y + w_l * lx
    delta = th - thl
    cd, sd = math.cos(delta), math.sin(delta)
    return a * cd + b * sd, (b * cd - a * sd) / d, e_x, e_y


def formation_law(pose, vl_pose, vl_twist, slot, cfg: ControllerConfig) -> LawOutput:
    """The corrected law for one agent: pose (3,), VL pose (3,), VL twist (2,), slot (2,)."""
    x, y, th = (float(c) for c in pose)
    xl, yl, thl = (float(c) for c in vl_pose)
    v_raw, w_raw, e_x, e_y = _raw(x, y, th, xl, yl, thl, float(vl_twist[0]), float(vl_twist[1]),
                                  float(slot[0]), float(slot[1]), cfg)
    v_raw, w_raw = float(v_raw), float(w_raw)
    v, w = saturate(v_raw, w_raw, cfg)
    return LawOutput(v, w, float(e_x), float(e_y), v_raw, w_raw)
