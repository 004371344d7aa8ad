"""Two runs' metrics.json side by side: every figure they differ in (docs/design.md section 1:
a lockstep fleet, on one host or several, gives ``simulate``'s figures bit for bit).

Wall-clock figures (loop latency, agents' compute time) exist only where there is a network
and are left out; floats are equal within 1e-9 (JSON's round trip keeps them exact; the margin
only forgives a printer that shortens them).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

WALL_CLOCK = frozenset({".latency_ms", ".agent_compute_ms"})


def metric_differences(a: Any, b: Any, path: str = "") -> Iterator[tuple[str, Any, Any]]:
    """(path, a, b) of every figure two metrics.json differ in, wall-clock figures aside."""
    if path in WALL_CLOCK:
        return
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            yield from metric_differences(a.get(k), b.get(k), f"{path}.{k}")
    elif isinstance(a, float) and isinstance(b, float):
        if abs(a - b) > 1e-9:
            yield path, a, b
    elif a != b:
        yield path, a, b
