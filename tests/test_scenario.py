"""Scenario YAML: the shipped configs load, bad input names file and key path, profiles."""

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from rodsim.config import load_scenario
from rodsim.config.common import ProfileConfig
from rodsim.config.scenario import METHODS
from rodsim.errors import InputError
from rodsim.scene.loads import Profile

CONFIGS = sorted((Path(__file__).parent.parent / "configs" / "scenarios").rglob("*.yaml"))
BASE = "time: {dt: 0.01, duration: 1.0}\n"


def _load(tmp_path, text):
    path = tmp_path / "case.yaml"
    path.write_text(textwrap.dedent(text))
    return load_scenario(path)


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_scenarios_load(path):
    scenario = load_scenario(path)
    assert scenario.method in METHODS
    assert scenario.time.steps >= 1 and scenario.text


def test_full_scenario_reads_every_section(tmp_path):
    scenario = _load(tmp_path, """
        loads:
          gravity: {acceleration: [0, -9.8, 0], profile: {ramp: {duration: 0.5}}}
          point:
            - {nodes: [3], force: [0, -1, 0], frame: node, profile: {sine: {frequency: 2}}}
            - {select: {nearest: [0.2, 0, 0]}, torque: [0, 0, 0.1]}
        damping: {mass: 0.5, stiffness: 0.001}
        time: {dt: 0.0333333333, duration: 5.0}
        method: linear_full
        initial: {velocity: [{velocity: [0, 0, 1]}, {nodes: [0, 1], angular_velocity: [0, 0, 2]}]}
        support: {rotation: {axis: [0, 0, 2], rate: 1.0, profile: {smooth_ramp: {duration: 1}}}}
        solver: {iterations: 12, tolerance: 1e-12, spectral_radius: 0.8}
        output: {every: 2, fields: [position, velocity], energy: false}
        checks: {energy_factor: 1e3}
        render: {size: [320, 240], anything: goes}
        """)
    assert scenario.time.steps == 150  # 5 / 0.0333333333 rounds to a whole 150
    assert scenario.loads.gravity.profile == ProfileConfig(kind="ramp", duration=0.5)
    assert scenario.loads.point[0].frame == "node"
    assert scenario.loads.point[1].selector.nearest == (0.2, 0.0, 0.0)
    assert scenario.support.rotation.axis == (0.0, 0.0, 1.0)  # normalised
    assert scenario.initial_velocity[1].selector.nodes == (0, 1)
    assert scenario.output.fields == ("position", "velocity")
    assert scenario.solver.spectral_radius == 0.8
    assert scenario.render == {"size": [320, 240], "anything": "goes"}


@pytest.mark.parametrize(("text", "message"), [
    ("method: modal_warp\n", "case.yaml: method: must be one of"),
    ("method: modal_warp\n", "did you mean 'modal_warping'"),
    ("loads: {gravity: [0, -9.8]}\n", "case.yaml: loads.gravity: must be a list of 3 numbers"),
    ("loads: {point: [{force: [0, 1, 0]}]}\n", "loads.point[0]: missing nodes or select"),
    ("loads: {point: [{nodes: [1], frame: body}]}\n", "loads.point[0].frame: must be one of"),
    ("loads: {point: [{nodes: [1], profile: {ramp: {}}}]}\n",
     "loads.point[0].profile.ramp.duration: missing required key"),
    ("loads: {point: [{nodes: [1], profile: linear}]}\n", "loads.point[0].profile: a profile"),
    ("damping: {mass: -1}\n", "damping.mass: must be >= 0"),
    ("output: {fields: [rotation]}\n", "output.fields: must include position"),
    ("output: {fields: [position, colour]}\n", "unknown field 'colour'"),
    ("support: {}\n", "support: needs rotation, translation or keyframes"),
    ("support: {rotation: {axis: [0, 0, 0], rate: 1}}\n", "support.rotation.axis: must not be"),
    ("support: {keyframes: [{time: 0}, {time: 0}]}\n", "keyframe times must increase"),
    ("support: {keyframes: [{time: 1}, {time: 2}]}\n", "support.keyframes[0]: the first"),
    ("damping: {mas: 1}\n", "damping.mas: unknown key; did you mean 'mass'?"),
])
def test_bad_input_names_the_key(tmp_path, text, message):
    with pytest.raises(InputError) as error:
        _load(tmp_path, BASE + text)
    assert message in str(error.value)
    assert "\n" not in str(error.value)


def test_time_must_be_whole_steps(tmp_path):
    with pytest.raises(InputError, match=r"time.duration: duration 1.005 s is not a whole"):
        _load(tmp_path, "time: {dt: 0.01, duration: 1.005}\n")
    with pytest.raises(InputError, match="give exactly one of duration"):
        _load(tmp_path, "time: {dt: 0.01}\n")
    assert _load(tmp_path, "time: {dt: 0.01, steps: 7}\n").time.steps == 7


PROFILES = [ProfileConfig(), ProfileConfig(kind="ramp", start=0.2, duration=0.5),
            ProfileConfig(kind="smooth_ramp", start=0.1, duration=0.7),
            ProfileConfig(kind="sine", frequency=1.5, phase=0.3),
            ProfileConfig(kind="pulse", start=0.25, duration=0.25)]


@pytest.mark.parametrize("config", PROFILES, ids=lambda c: c.kind)
def test_profile_integral_and_rate_are_consistent(config):
    """integral(t) = quad of value; rate = central difference of value where smooth."""
    profile = Profile(config)
    kinks = [config.start, config.start + config.duration]
    for t in (0.0, 0.15, 0.33, 0.6, 1.2):
        reference, _ = quad(profile.value, 0.0, t, points=[k for k in kinks if 0 < k < t],
                            limit=200)
        assert math.isclose(profile.integral(t), reference, rel_tol=1e-9, abs_tol=1e-12)
        if all(abs(t - k) > 1e-3 for k in kinks) or config.kind in ("constant", "sine"):
            h = 1e-6
            slope = (profile.value(t + h) - profile.value(t - h)) / (2 * h)
            assert math.isclose(profile.rate(t), slope, rel_tol=1e-6, abs_tol=1e-6)
    values = np.array([profile.value(t) for t in np.linspace(0, 2, 201)])
    assert np.all(np.abs(values) <= 1.0)
