"""``initial.velocity`` means world velocities for every method that takes a moving
support (``rodsim.scene.supports.support_frame_velocity``): a rod given its support's
rigid velocity at t = 0 starts, and stays, at rest in the support's frame."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipelines"))
import southwell  # noqa: E402

METHODS = ("modal_warping", "modal_warping_edges", "linear_full", "linear_modal",
           "nonlinear_full")
SCENARIO = """support:
  rotation: {axis: [0.0, 0.0, 1.0], rate: 1.0, center: [0.0, 0.0, 0.0]}
  translation: {velocity: [0.1, 0.0, 0.05]}
time: {dt: 0.004, duration: 0.4}
method: METHOD
output: {every: 1, fields: [position, rotation], energy: false}
"""


@pytest.fixture(scope="module")
def rod():
    return southwell.paper_rod()


@pytest.mark.parametrize("method", METHODS)
def test_a_rod_moving_rigidly_with_its_support_stays_undeformed(rod, method, tmp_path):
    """The paper rod on a support spinning at 1 rad/s about z through its clamp and
    translating at (0.1, 0, 0.05) m/s from t = 0, given the support's rigid velocity
    omega x x + d' (world axes): over 100 steps its nodes stay within 2e-6 m of their
    rest places in the support's frame (the centrifugal stretch, about 1e-7 m, is all
    that moves them; a method that took the world velocity as a body-frame one would
    start 0.2 m/s off at the tip and move centimetres)."""
    from rodsim.commands.run import build_model
    from rodsim.config import load_scenario
    from rodsim.methods.registry import MODELESS_METHODS, make_stepper
    from rodsim.scene.supports import support_motion
    from rodsim.simulate import simulate

    path = tmp_path / "rigid.yaml"
    path.write_text(SCENARIO.replace("METHOD", method))
    scenario = load_scenario(path)
    basis = None if method in MODELESS_METHODS else rod.basis
    model = build_model(scenario, rod.graph, basis)
    stepper = make_stepper(method, model, steps=scenario.time.steps)
    motion = support_motion(scenario.support)
    rest = rod.graph.node_position
    worst = []

    def sink(frame) -> None:
        pose = motion.state(frame.time)
        body = (frame.arrays["position"] - pose.pivot - pose.offset) @ pose.rotation
        worst.append(float(np.abs(body + pose.pivot - rest).max()))

    velocity = southwell.world_velocity(motion.state(0.0), rest,
                                        np.zeros((rod.graph.node_count, 6)))
    simulate(stepper, stepper.initial_state(velocity), steps=scenario.time.steps,
             fields=("position",), energy=False, sink=sink)
    assert len(worst) > 50
    assert max(worst) < 2e-6
