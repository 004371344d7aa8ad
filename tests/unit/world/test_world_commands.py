"""``CommandHold``: the world's cmd_timeout defence (a silent agent's UGV brakes to rest)."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.world.commands import CommandHold


def test_fresh_commands_pass_through_unchanged():
    hold = CommandHold(2, dt_s=0.1, cmd_timeout_s=0.5, max_decel_mps2=0.6)
    for k in range(20):
        hold.received(0, 0.3, 0.1 * k)
        hold.received(1, -0.2, 0.0)
        assert np.array_equal(hold.twists(), [[0.3, 0.1 * k], [-0.2, 0.0]])
    assert not hold.braking().any()


def test_a_silent_agent_holds_then_brakes_to_rest_without_turning():
    hold = CommandHold(2, dt_s=0.1, cmd_timeout_s=0.5, max_decel_mps2=0.6)
    hold.received(0, 0.3, 0.4)
    hold.received(1, 0.3, 0.4)
    hold.twists()
    v = []
    for _ in range(12):
        hold.received(1, 0.3, 0.4)  # agent 2 goes on; agent 1 fell silent
        out = hold.twists()
        assert np.array_equal(out[1], [0.3, 0.4])
        v.append(out[0].copy())
    v = np.array(v)
    assert np.allclose(v[:4], [0.3, 0.4])  # held for the timeout (ticks 1-4 after the last)
    assert v[4, 1] == 0.0 and v[4, 0] == pytest.approx(0.24)  # then 0.06 m/s less per tick
    assert np.allclose(v[8:], 0.0)  # at rest, and it stays there
    hold.received(0, 0.1, 0.0)  # commands again: it is driven again
    assert np.array_equal(hold.twists()[0], [0.1, 0.0])


def test_reversing_robot_brakes_toward_zero_too():
    hold = CommandHold(1, dt_s=0.1, cmd_timeout_s=0.1, max_decel_mps2=1.0)
    hold.received(0, -0.25, 0.0)
    hold.twists()
    out = [hold.twists()[0, 0] for _ in range(4)]
    assert out == pytest.approx([-0.15, -0.05, 0.0, 0.0])
