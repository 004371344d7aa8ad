"""An agent's checkpoint: what a restarted agent resumes from (docs/design.md section 6).

Owns the file format and its atomic write: the last pose estimate, its covariance, the odometry
pose it was computed with and the tick, as JSON, written to a temporary file and renamed over
the old one, so a kill at any instant leaves either the previous checkpoint or the new one,
never half of one. ``load`` refuses anything malformed (the agent then starts from its slot's
initial pose and says so); a checkpoint of another agent is refused too.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dfcoa_net.rundir.files import write_atomic


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used; the message names the file and the reason."""


@dataclass(frozen=True)
class Checkpoint:
    agent_id: int
    tick: int
    pose: np.ndarray  # (3,) estimate, map frame
    cov: np.ndarray  # (3, 3)
    odom_pose: np.ndarray  # (3,) the odometry pose of the same tick

    def save(self, path: Path) -> None:
        data = {"agent_id": self.agent_id, "tick": self.tick, "pose": list(map(float, self.pose)),
                "cov": [list(map(float, r)) for r in self.cov],
                "odom_pose": list(map(float, self.odom_pose))}
        write_atomic(Path(path), json.dumps(data))


def load(path: Path, agent_id: int) -> Checkpoint:
    """The checkpoint in ``path``; raises ``CheckpointError`` saying why it is unusable."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise CheckpointError(f"{path}: no checkpoint") from exc
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: unreadable ({exc})") from exc
    try:
        ck = Checkpoint(int(data["agent_id"]), int(data["tick"]),
                        np.asarray(data["pose"], dtype=float),
                        np.asarray(data["cov"], dtype=float),
                        np.asarray(data["odom_pose"], dtype=float))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: malformed ({exc!r})") from exc
    if ck.agent_id != agent_id:
        raise CheckpointError(f"{path}: belongs to agent {ck.agent_id}, not {agent_id}")
    if ck.pose.shape != (3,) or ck.odom_pose.shape != (3,) or ck.cov.shape != (3, 3):
        raise CheckpointError(f"{path}: pose, odom_pose must be (3,), cov (3, 3)")
    if not (np.isfinite(ck.pose).all() and np.isfinite(ck.odom_pose).all()
            and np.isfinite(ck.cov).all()) or ck.tick < 0:
        raise CheckpointError(f"{path}: non-finite values or a negative tick")
    if not (np.allclose(ck.cov, ck.cov.T) and all(ck.cov[i, i] >= 0 for i in range(3))
            and math.isfinite(float(np.trace(ck.cov)))):
        raise CheckpointError(f"{path}: cov is not a covariance")
    return ck
