"""A recorded real laser log in CARMEN format, as MCL reads it (``dfcoa-net localize``).

Pure: parses lines already read (the command opens the file, gzip or not). The format
(Radish's corrected logs, as the project's laser data holds them):

- ``FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ...``: n ranges over 180 degrees,
  the first beam at -90 degrees; x y theta is the SLAM-corrected laser pose (the reference);
- ``ODOM x y theta ...``: after each scan the wheel odometry restarts from the corrected pose,
  so the raw odometry increment from scan k-1 to scan k is inverse(corrected pose k-1)
  composed with the last ODOM pose before scan k.

``LaserLog.odometry`` chains those increments into one odometry-frame trajectory (what a robot's
wheel odometry would have reported), anchored at the first corrected pose. A range at the
log's maximum reading is no return (+inf).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from dfcoa_net.geometry import wrap_angle_scalar
from dfcoa_net.maps import OccupancyGrid


class LogError(ValueError):
    """A log that is not a CARMEN laser log; the message says which line and why."""


@dataclass(frozen=True)
class LaserLog:
    ranges_m: np.ndarray  # (K, n) float32, +inf where there was no return
    truth: np.ndarray  # (K, 3) the corrected poses
    odometry: np.ndarray  # (K, 3) the raw wheel odometry, chained (odometry frame)
    t_s: np.ndarray  # (K,) the scans' timestamps
    max_range_m: float  # the sensor's no-return reading
    angle_min_rad: float = -math.pi / 2

    @property
    def n_beams(self) -> int:
        return int(self.ranges_m.shape[1])

    @property
    def angle_increment_rad(self) -> float:
        # 180 degrees: 181 or 361 beams include both ends (1 or 0.5 degrees apart); 180 or 360
        # beams stop one step short of +90 degrees
        n = self.n_beams
        return math.pi / (n - 1) if n % 2 else math.pi / n


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a (+) b: pose b expressed in a's frame, put into the world."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     wrap_angle_scalar(a[2] + b[2])])


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """inverse(a) (+) b: pose b in a's frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle_scalar(b[2] - a[2])])


def parse_carmen(lines: Iterable[str], source: str = "log") -> LaserLog:
    scans, truth, stamps, odo_before = [], [], [], []
    last_odom: np.ndarray | None = None
    for no, line in enumerate(lines, 1):
        parts = line.split()
        if not parts or parts[0] not in ("FLASER", "ODOM"):
            continue
        try:
            if parts[0] == "ODOM":
                last_odom = np.array([float(v) for v in parts[1:4]])
                continue
            n = int(parts[1])
            vals = [float(v) for v in parts[2:2 + n + 6]]
            if n < 2 or len(vals) < n + 6:
                raise ValueError(f"{n} ranges announced, {len(parts) - 2} values")
            stamp = float(parts[-3]) if len(parts) >= 2 + n + 6 + 3 else float(len(scans))
        except (ValueError, IndexError) as exc:
            raise LogError(f"{source}: line {no}: not a CARMEN {parts[0]} line ({exc})") from None
        scans.append(vals[:n])
        truth.append(vals[n:n + 3])
        odo_before.append(last_odom)
        stamps.append(stamp)
    if len(scans) < 2:
        raise LogError(f"{source}: {len(scans)} FLASER lines (a laser log needs at least 2)")
    if len({len(s) for s in scans}) != 1:
        raise LogError(f"{source}: the scans do not all have the same number of beams")
    ranges = np.asarray(scans, dtype=np.float32)
    max_range = float(ranges.max())
    ranges[ranges >= max_range - 1e-6] = np.inf  # the sensor's "nothing there"
    truth_a = np.asarray(truth, dtype=float)
    odom = np.empty_like(truth_a)
    odom[0] = truth_a[0]
    for k in range(1, len(truth_a)):
        # the raw increment since scan k-1 (an absent ODOM line: the corrected one, no error)
        end = odo_before[k] if odo_before[k] is not None else truth_a[k]
        odom[k] = _compose(odom[k - 1], _relative(truth_a[k - 1], end))
    return LaserLog(ranges, truth_a, odom, np.asarray(stamps, dtype=float), max_range)


def map_from_log(log: LaserLog, resolution_m: float = 0.05, min_hits: int = 2,
                 margin_m: float = 1.0) -> OccupancyGrid:
    """An occupancy grid of the log's returns seen from its corrected poses: a cell is blocked
    where at least ``min_hits`` beam end points fall (a likelihood field needs the obstacles
    only). The map frame is the log's."""
    c, s = np.cos(log.truth[:, 2]), np.sin(log.truth[:, 2])
    ang = log.angle_min_rad + log.angle_increment_rad * np.arange(log.n_beams)
    ok = np.isfinite(log.ranges_m)
    r = np.where(ok, log.ranges_m, 0.0).astype(float)
    bx, by = r * np.cos(ang), r * np.sin(ang)  # (K, n) in the laser frame
    x = log.truth[:, 0:1] + c[:, None] * bx - s[:, None] * by
    y = log.truth[:, 1:2] + s[:, None] * bx + c[:, None] * by
    x, y = x[ok], y[ok]
    x0, y0 = float(x.min()) - margin_m, float(y.min()) - margin_m
    cols = int(math.ceil((float(x.max()) + margin_m - x0) / resolution_m))
    rows = int(math.ceil((float(y.max()) + margin_m - y0) / resolution_m))
    hits = np.zeros((rows, cols), dtype=np.int32)
    np.add.at(hits, (((y - y0) / resolution_m).astype(int), ((x - x0) / resolution_m).astype(int)),
              1)
    return OccupancyGrid(hits >= min_hits, resolution_m, (x0, y0), source="log returns")
