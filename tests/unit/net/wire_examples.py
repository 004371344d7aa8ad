"""One valid message of every kind (fixed values) and the limits the codec tests decode with."""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.net import messages as M
from dfcoa_net.state import (
    AgentStatus,
    Clock,
    Command,
    Event,
    LatencyInterval,
    MissionEnd,
    Plan,
    ScenarioDigest,
    SensorFrame,
    SeqCounts,
    TruthFrame,
    VLState,
)

LIM = M.Limits(max_agents=8, max_beams=512, max_waypoints=200, max_neighbours=16)
EXAMPLES = {
    "clock": Clock(7, 0.7),
    "vl_state": VLState(7, 0.7, np.array([1.0, 2.0, 0.5]), np.array([0.3, 0.1]), False, 0.2),
    "vl_plan": Plan(np.array([[0.0, 0.0], [1.0, 2.0]]), 42, 2.24, 0.01),
    "sensors": SensorFrame(2, 7, 0.7, -math.pi, math.pi / 180,
                           np.array([1.0, np.inf, np.nan, 0.0], np.float32),
                           np.array([1.0, 2.0, 0.5]), np.array([3.0, 4.0])),
    "cmd": Command(2, 7, 3, 0.4, -0.2, 0.001),
    "status": AgentStatus(2, 7, np.array([1.0, 2.0, 0.5]), np.diag([0.1, 0.2, 0.3]), 0.1, -0.1,
                          "avoid", 500, np.array([[3.0, 4.0]]), 0.25, 0.002),
    "truth": TruthFrame(7, 0.8, np.zeros((3, 3)), np.zeros((3, 2)),
                        np.array([True, True, False]), [(0, "map"), (2, "robot")],
                        np.array([0.4, np.nan, 1.2]), 1),
    "event": Event("supervisor", "kill", "agent2", "start", 7, 0.7, 1.7e9, "SIGKILL"),
    "end": MissionEnd(864, "goal", 0, 2, "0f" * 16),
    "hdr": LatencyInterval("agent3", "control_loop", 1.7e9, 1.7e9 + 10, 100, 12.5, 20.1,
                           "HISTFAAAACh4nJNpmSzMwMDAxQABzFCaEUKzQ2gmCM0CoZkgNCOEBgAyRgEV"),
    "seqs": SeqCounts("world", 1.7e9, 1.7e9 + 10,
                      [("ugv-3-cmd", "agent3-1234", True, 100, 1, 0, 0)]),
    "scenario": ScenarioDigest("0123456789abcdef"),
}
