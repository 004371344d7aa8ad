"""``wrap_angle``: one semantics, (-pi, pi], for Python floats, numpy scalars and arrays."""

import math

import numpy as np

from dfcoa_net.geometry import wrap_angle, wrap_angle_scalar


def test_scalar_path_equals_the_array_path_bit_for_bit():
    rng = np.random.default_rng(0)
    xs = np.concatenate([rng.uniform(-40.0, 40.0, 20000), rng.uniform(-1e6, 1e6, 2000),
                         [0.0, -0.0, math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 2 * math.pi]])
    ref = wrap_angle(xs)
    got = np.array([wrap_angle(float(x)) for x in xs])
    np.testing.assert_array_equal(got, ref)
    assert all(type(wrap_angle(v)) is float for v in (1, 2.5, np.float64(7.0), np.float32(7.0)))


def test_range_and_edges():
    assert wrap_angle(-math.pi) == math.pi and wrap_angle(math.pi) == math.pi
    assert wrap_angle(3) == 3.0 and wrap_angle(4) == 4.0 - 2 * math.pi
    w = wrap_angle(np.linspace(-20, 20, 1001))
    assert np.all((w > -math.pi) & (w <= math.pi))
    assert wrap_angle(np.array(7.0)) == wrap_angle(7.0)
    assert math.isclose(wrap_angle(5.0), wrap_angle_scalar(5.0), abs_tol=1e-15)
