"""The spinning-cantilever harness (pipelines/southwell.py, issue 19): its frequency fit,
and every method that takes a moving support on the non-rotating case (a support that
spins at rate 0: the moving-support path with zero inertial loads) against the beam.

The rotating cases (Omega = 0.5 and 2 omega_1 against rodsim.reference.rotating_beam
within 1%, flapwise and lagwise) run for the modal methods and linear_full, which hold
the support's first-order stiffness (rodsim.scene.spin_stiffness; before it, linear_full
and linear_modal did not stiffen at all and the warping methods stiffened flapwise and
lagwise alike, +3.0% / +13.1% flapwise, +14.6% / +111% lagwise). nonlinear_full's (exact,
within 0.3%) take about 3.5 minutes: they run only with RODSIM_SOUTHWELL=1.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipelines"))
import southwell  # noqa: E402

from rodsim.reference import beam  # noqa: E402

SUPPORT_METHODS = ("modal_warping", "modal_warping_edges", "linear_full", "linear_modal",
                   "nonlinear_full")
REFUSING = ("modal_chain", "modal_exact")


@pytest.fixture(scope="module")
def rod():
    return southwell.paper_rod()


def test_the_fit_finds_a_frequency_beside_a_second_one():
    """A 1.6 Hz sinusoid with an offset, 10% of a 9 Hz one and noise, 3 s at 2 ms (the
    9 Hz part's slope is half the main one's: the zero crossings are useless): its
    frequency to 5e-4 (measured 1.4e-4, the one-sinusoid fit's bias from the other over
    five periods)."""
    times = np.arange(0.0, 3.0, 0.002)
    rng = np.random.default_rng(1)
    signal = (1e-4 + 2e-4 * np.cos(2 * math.pi * 1.6 * times + 0.3)
              + 2e-5 * np.sin(2 * math.pi * 9.0 * times) + 1e-6 * rng.standard_normal(times.size))
    frequency, spread = southwell.fitted_frequency(times, signal)
    assert frequency == pytest.approx(1.6, rel=5e-4)
    assert spread < 0.1


def test_the_world_velocity_adds_the_rigid_spin(rod):
    """A body at rest in the support's frame moves with Omega x x in the world."""
    from rodsim.scene.supports import support_motion

    scenario_rate = 3.0
    pose = support_motion(_support(scenario_rate)).state(0.0)
    world = southwell.world_velocity(pose, rod.graph.node_position,
                                     np.zeros((rod.graph.node_count, 6)))
    x = rod.graph.node_position[:, 0]
    np.testing.assert_allclose(world[:, 1], scenario_rate * x, atol=1e-15)
    np.testing.assert_allclose(world[:, 5], scenario_rate)
    assert not np.any(world[:, [0, 2, 3, 4]])


def _support(rate: float):
    from rodsim.config.common import ProfileConfig
    from rodsim.config.motion import RotationMotionConfig, SupportConfig

    return SupportConfig(rotation=RotationMotionConfig(axis=(0.0, 0.0, 1.0), rate=rate,
                                                       center=(0.0, 0.0, 0.0),
                                                       profile=ProfileConfig()))


@pytest.mark.parametrize("method", SUPPORT_METHODS)
def test_no_spin_gives_the_beam_frequency(rod, method):
    """Omega = 0 through the support path: each method's flapwise tip frequency within 1%
    of the clamped-free beam's 1.39898 Hz (measured within 0.015%: 31 elements or 8
    modes, dt 4 ms; 2.2 s, three periods)."""
    expected = beam.bending_frequencies(1, rod.length, rod.bending_stiffness,
                                        rod.mass_per_length)[0]
    row = southwell.measure(rod, method, 0.0, dt=0.004, duration=2.2)
    assert not row.refused
    assert row.reference == pytest.approx(expected, rel=1e-12)
    assert row.measured == pytest.approx(expected, rel=1e-2)
    assert row.spread < 0.05


@pytest.mark.parametrize("method", REFUSING)
def test_methods_without_moving_supports_refuse_them(rod, method):
    row = southwell.measure(rod, method, 0.5, dt=0.004, duration=0.1)
    assert "support" in row.refused and math.isnan(row.measured)


FAST_METHODS = ("modal_warping", "modal_warping_edges", "linear_full", "linear_modal")


@pytest.mark.parametrize("motion", ("flapwise", "lagwise"))
@pytest.mark.parametrize("ratio", (0.5, 2.0))
@pytest.mark.parametrize("method", FAST_METHODS)
def test_spinning_frequency_matches_rayleigh_ritz(rod, method, ratio, motion):
    """Issue 19's must-show: the first bending frequency at Omega = ratio omega_1 within
    1% of the Rayleigh-Ritz reference (flapwise: the Southwell stiffening; lagwise: with
    its centrifugal softening), dt 4 ms over 2.5 s (at dt 2 ms over 4 s, measured within
    0.1% for each of these methods; +13% / +111% for modal_warping at 2 omega_1 before
    the support's first-order stiffness, -58% flapwise for the linear methods)."""
    row = southwell.measure(rod, method, ratio, motion, dt=0.004, duration=2.5)
    assert row.measured == pytest.approx(row.reference, rel=1e-2)


@pytest.mark.skipif(os.environ.get("RODSIM_SOUTHWELL") != "1",
                    reason="slow (about 3.5 minutes); RODSIM_SOUTHWELL=1 runs it")
@pytest.mark.parametrize("motion", ("flapwise", "lagwise"))
@pytest.mark.parametrize("ratio", (0.5, 2.0))
def test_nonlinear_full_spinning_frequency_matches_rayleigh_ritz(rod, ratio, motion):
    """As above for the geometrically exact ``nonlinear_full`` (world frame), dt 2 ms
    over 4 s (measured within 0.3%)."""
    row = southwell.measure(rod, "nonlinear_full", ratio, motion)
    assert row.measured == pytest.approx(row.reference, rel=1e-2)
