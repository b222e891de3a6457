"""The inertial loads of a moving support in few patterns (``AxisMotion.coefficient_span``,
``Forcing.world_span``): a kernel reads each pattern at every node of every force
evaluation, so the rocking fish's 15 inertial patterns became 2. The span must hold the
body-frame coefficients at every time, for every profile."""

from __future__ import annotations

import numpy as np
import pytest

from rodsim.config.common import ProfileConfig
from rodsim.scene.loads import LoadPattern, LoadSet, Profile, build_forcing
from rodsim.scene.supports import INERTIAL_PATTERN_COUNT, AxisMotion, KeyframeMotion

RNG = np.random.default_rng(7)
TIMES = RNG.uniform(0.0, 7.0, size=200)
SINE = Profile(ProfileConfig(kind="sine", frequency=0.4, phase=0.3))
RAMP = Profile(ProfileConfig(kind="smooth_ramp", start=0.5, duration=2.0))


def _motion(axis, rate, velocity=(0.0, 0.0, 0.0), pivot=(0.3, -0.2, 0.1)):
    axis = np.asarray(axis, dtype=np.float64)
    return AxisMotion(axis=axis / np.linalg.norm(axis), rate=rate,
                      pivot=np.asarray(pivot, dtype=np.float64), rate_profile=SINE,
                      velocity=np.asarray(velocity, dtype=np.float64),
                      velocity_profile=RAMP)


# (motion, gravity, rank): the rocking base (fig. 6), the swinging sphere's (gravity
# normal to the axis: every uniform direction), gravity along the axis (it never turns),
# a translation without rotation (two fixed directions), keyframes (all 15).
CASES = [
    (_motion([0.0, 1.0, 0.0], 0.8), np.zeros(3), 2),
    (_motion([1.0, 0.0, 0.0], 1.645), np.array([0.0, 0.0, 9.8]), 5),
    (_motion([0.0, 0.0, 1.0], 2.0, velocity=(0.0, 0.0, 0.3)), np.array([0.0, 0.0, -9.8]), 3),
    (_motion([0.0, 0.0, 1.0], 0.0, velocity=(0.1, 0.2, 0.0)), np.array([0.0, -9.8, 0.0]), 2),
    (_motion([0.3, 1.0, 0.2], 6.0, velocity=(0.0, 0.0, 0.4)), np.array([0.0, -9.8, 0.0]), 5),
    (KeyframeMotion(np.array([0.0, 0.5, 1.0]), np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.2, 0]]),
                    np.array([[0.0, 0, 0], [0.0, 0, 1.2], [0.4, 0.0, 0.3]])),
     np.array([0.0, -9.8, 0.0]), 15),
]


@pytest.mark.parametrize("motion, gravity, rank", CASES)
def test_the_span_holds_the_coefficients_at_every_time(motion, gravity, rank):
    span = motion.coefficient_span(gravity)
    assert span.shape == (rank, INERTIAL_PATTERN_COUNT)
    np.testing.assert_allclose(span @ span.T, np.eye(rank), atol=1e-15)
    for t in TIMES:
        c = motion.state(t).body_coefficients(gravity)
        # c is in the span: its projection on the rows gives it back to rounding
        np.testing.assert_allclose(span.T @ (span @ c), c, rtol=0,
                                   atol=1e-14 * max(np.abs(c).max(), 1.0))


def test_the_loads_of_the_spanned_patterns_are_the_loads():
    """A world point load (its own pattern) beside the inertial ones: c . W = (V c) . (V W)
    at every time, W the (P, N, 6) patterns."""
    motion, gravity, _ = CASES[1]
    node_count = 7
    inertial = RNG.normal(size=(INERTIAL_PATTERN_COUNT, node_count, 6))
    point = LoadPattern(name="point", nodes=np.array([6]), values=RNG.normal(size=(1, 6)),
                        frame="world", profile=SINE)
    loads = LoadSet(patterns=(point,), gravity=gravity, gravity_profile=Profile(),
                    gravity_load=np.zeros((node_count, 6)))
    forcing = build_forcing(loads, motion=motion, inertial=inertial)
    span = forcing.world_span
    assert span.shape == (1 + 5, 1 + INERTIAL_PATTERN_COUNT)
    spanned = np.tensordot(span, forcing.world_values, axes=1)
    for t in TIMES[:20]:
        c = forcing.coefficients(t)[0]
        expected = np.tensordot(c, forcing.world_values, axes=1)
        np.testing.assert_allclose(np.tensordot(span @ c, spanned, axes=1), expected,
                                   rtol=0, atol=1e-13 * np.abs(expected).max())
