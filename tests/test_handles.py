"""``handles:``: constrained node sets moving on their own (issue 20): a rope held at its
two ends by hands that move together and apart again, with nonlinear_full; and the bad
handle inputs refused with one line."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from rodsim.cli import main as cli
from rodsim.storage.trajectory_file import read_trajectory

LENGTH = 1.0  # m
NODES = 21
# A 5 mm nylon-like rope (E = 1 GPa): under its weight its tension stretches it by about
# 1e-5, so the rope keeps its length and the test reads the handles' kinematics.
STRUCTURE = f"""\
geometry:
  line: {{start: [0.0, 0.0, 0.0], end: [{LENGTH}, 0.0, 0.0], nodes: {NODES}}}
section: {{shape: circle, diameter: 0.005}}
material: {{density: 1100.0, youngs_modulus: 1.0e9, poisson_ratio: 0.4}}
constraints:
  - {{nodes: [0, {NODES - 1}], fix: position}}
modes: {{count: 4}}
"""
# Keyframed displacements of each hand: in by 0.2 m each in 1 s, out to 0.05 m short of
# straight by 2 s, held to 3 s; the right hand also rises 0.1 m.
TIMES = [0.0, 1.0, 2.0]
LEFT = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.05, 0.0, 0.0]]
RIGHT = [[0.0, 0.0, 0.0], [-0.2, 0.1, 0.0], [-0.05, 0.1, 0.0]]


def _keyframes(path) -> str:
    return ", ".join(f"{{time: {t}, position: {p}}}" for t, p in zip(TIMES, path, strict=True))


def _files(folder, handles: str, *, method="nonlinear_full"):
    structure = folder / "rope.yaml"
    structure.write_text(STRUCTURE)
    graph = folder / "rope.h5"
    assert cli(["build", "--config", str(structure), "-o", str(graph)]) == 0
    scenario = folder / "hands.yaml"
    scenario.write_text(textwrap.dedent(f"""\
        loads: {{gravity: [0.0, -9.8, 0.0]}}
        damping: {{mass: 1.0}}
        time: {{dt: 0.0333333333333333, duration: 3.0}}
        method: {method}
        output: {{every: 1, fields: [position], energy: false}}
        """) + handles)
    return structure, graph, scenario


def test_a_rope_held_by_two_hands_follows_them_and_keeps_its_length(tmp_path):
    """At dt = 1/30: each hand's node is on its own keyframed path (the clamped C2 spline
    through its keyframes, computed here) at every frame, and the rope's length (the sum
    of its rods) stays within 0.1% of its rest length while it sags, goes slack between the
    closing hands and is drawn nearly straight again."""
    handles = (f"handles:\n  - {{nodes: [0], keyframes: [{_keyframes(LEFT)}]}}\n"
               f"  - {{nodes: [{NODES - 1}], keyframes: [{_keyframes(RIGHT)}]}}\n")
    _, graph, scenario = _files(tmp_path, handles)
    output = tmp_path / "hands.h5"
    assert cli(["run", str(scenario), "--graph", str(graph), "-o", str(output)]) == 0
    run = read_trajectory(output)
    rest = np.array([[0.0, 0.0, 0.0], [LENGTH, 0.0, 0.0]])
    for node, path, start in ((0, LEFT, rest[0]), (NODES - 1, RIGHT, rest[1])):
        spline = CubicSpline(TIMES, np.array(path), axis=0, bc_type="clamped")
        expected = start + spline(np.minimum(run.time, TIMES[-1]))
        np.testing.assert_allclose(run.node_position[:, node], expected, rtol=0, atol=1e-12)
    rods = np.linalg.norm(np.diff(run.node_position, axis=1), axis=2).sum(axis=1)
    assert np.abs(rods / LENGTH - 1.0).max() <= 1e-3
    middle = run.node_position[:, NODES // 2]
    span = np.linalg.norm(run.node_position[:, -1] - run.node_position[:, 0], axis=1)
    assert span.min() < 0.65 * LENGTH and middle[:, 1].min() < -0.25  # it went slack, sagged


@pytest.mark.parametrize("handles, method, message", [
    ("handles:\n  - {nodes: [], translation: {velocity: [0.1, 0, 0]}}\n", "nonlinear_full",
     "must be a non-empty list"),
    ("handles:\n  - {select: {box: {min: [2, 2, 2], max: [3, 3, 3]}}, "
     "translation: {velocity: [0.1, 0, 0]}}\n", "nonlinear_full", "no node inside"),
    ("handles:\n  - {nodes: [0, 20], translation: {velocity: [0.1, 0, 0]}}\n"
     "  - {nodes: [20], translation: {velocity: [-0.1, 0, 0]}}\n", "nonlinear_full",
     "node 20 is also moved by handles[0]"),
    ("handles:\n  - {nodes: [5], translation: {velocity: [0.1, 0, 0]}}\n", "nonlinear_full",
     "node 5 is not constrained in the graph"),
    ("handles:\n  - {nodes: [0], translation: {velocity: [0.1, 0, 0]}}\n", "linear_full",
     "method linear_full moves no node set on its own"),
])
def test_bad_handles_are_refused_with_one_line(tmp_path, capsys, handles, method, message):
    _, graph, scenario = _files(tmp_path, handles, method=method)
    capsys.readouterr()
    output = tmp_path / "out.h5"
    arguments = ["run", str(scenario), "--graph", str(graph), "-o", str(output)]
    if method != "nonlinear_full":
        modes = tmp_path / "modes.h5"
        assert cli(["modes", str(graph), "--config", str(tmp_path / "rope.yaml"), "-o",
                    str(modes)]) == 0
        arguments += ["--modes", str(modes)]
        capsys.readouterr()
    assert cli(arguments) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "handles[" in error[0] and message in error[0], error
    assert not output.exists()


def test_handles_in_a_static_analysis_are_refused(tmp_path, capsys):
    handles = "handles:\n  - {nodes: [0], translation: {velocity: [0.1, 0, 0]}}\n"
    _, graph, scenario = _files(tmp_path, handles)
    scenario.write_text(scenario.read_text().replace(
        "time: {dt: 0.0333333333333333, duration: 3.0}", "analysis: static"))
    capsys.readouterr()
    output = tmp_path / "out.h5"
    assert cli(["run", str(scenario), "--graph", str(graph), "-o", str(output)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "handles" in error[0] and "analysis: static" in error[0]
    assert not output.exists()
