"""labkit.motion: the object trajectories x_o(t)."""

import math

import numpy as np
import pytest

from labkit import motion


def test_step_ramp_sinusoid_values():
    t = np.array([-1.0, 0.0, 0.5, 2.0])
    assert np.array_equal(motion.Step(0.2, t0=0.5)(t), [0, 0, 0.2, 0.2])
    assert np.allclose(motion.Ramp(0.1, t0=0.0)(t), [0, 0, 0.05, 0.2])
    assert np.allclose(motion.Sinusoid(1.0, 0.25)(t), [0, 0, math.sin(math.pi / 4), 0.0], atol=1e-12)


def test_samples_interpolate_and_hold_ends():
    m = motion.Samples([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
    assert np.allclose(m([-1, 0.5, 1.5, 3]), [0, 0.5, 0.5, 0])


@pytest.mark.parametrize("t, x", [([0, 0], [1, 2]), ([1, 0], [1, 2]), ([0, 1], [1]), ([0, 1], [1, math.inf]), ([0], [0])])
def test_bad_samples(t, x):
    with pytest.raises(ValueError):
        motion.Samples(t, x)


def test_as_motion():
    assert isinstance(motion.as_motion(0.3), motion.Step)
    assert isinstance(motion.as_motion(([0, 1], [0, 1])), motion.Samples)
    with pytest.raises(TypeError, match="x_o"):
        motion.as_motion("step")
    with pytest.raises(ValueError):
        motion.Step(math.nan)
    with pytest.raises(ValueError):
        motion.Sinusoid(1.0, -1.0)
