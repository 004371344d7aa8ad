"""Per-agent control, pure: formation geometry (Eq. 3-5, 30), the corrected formation law
(Eq. 15-28), improved VFH* with repulsion and the safety filter (Algorithm 1, Eq. 29), and
neighbour detection from the agent's own scan (docs/design.md section 6); ``kernels`` holds their
compiled inner loops. No I/O, no Zenoh."""

from dfcoa_net.control.formation import slot_offsets, slot_targets
from dfcoa_net.control.law import (
    LawOutput,
    formation_law,
    lyapunov,
    saturate,
)
from dfcoa_net.control.neighbours import Detections, NeighbourDetector, detect_neighbours
from dfcoa_net.control.vfh import FilterOutput, SafetyFilter, VfhResult, VfhStar

__all__ = [
    "Detections", "FilterOutput", "LawOutput", "NeighbourDetector", "SafetyFilter", "VfhResult",
    "VfhStar",
    "detect_neighbours", "formation_law", "lyapunov", "saturate", "slot_offsets", "slot_targets",
]
