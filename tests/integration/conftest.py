"""Real Zenoh on loopback: a router process on a free port for each test that asks."""

from __future__ import annotations

import pytest
from netutil import RouterProc, free_port


@pytest.fixture
def router():
    r = RouterProc(free_port())
    try:
        yield r
    finally:
        r.stop()
