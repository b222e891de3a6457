"""rodsim.compare metrics against closed-form cases, and ``rodsim compare`` end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rodsim import compare
from rodsim.cli import main as cli

ROOT = Path(__file__).resolve().parents[1]


def straight(count: int, length: float = 0.2) -> np.ndarray:
    return np.column_stack([np.linspace(0.0, length, count), np.zeros(count), np.zeros(count)])


def rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# -- chains and interpolation -------------------------------------------------------------------
def test_resample_chain_matches_numpy_interp_per_coordinate():
    rng = np.random.default_rng(3)
    steps = rng.uniform(0.5, 2.0, 9)
    fractions = np.concatenate([[0.0], np.cumsum(steps)]) / steps.sum()
    positions = rng.normal(size=(4, 10, 3))
    at = np.sort(rng.uniform(0.0, 1.0, 25))
    at[0], at[-1] = 0.0, 1.0
    result = compare.resample_chain(positions, fractions, at)
    expected = np.stack([[np.interp(at, fractions, positions[t, :, k]) for k in range(3)]
                         for t in range(4)]).transpose(0, 2, 1)
    np.testing.assert_allclose(result, expected, rtol=0, atol=1e-14)


def test_arc_fractions_and_chain_detection():
    rest = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 3.0, 0]])
    np.testing.assert_allclose(compare.arc_fractions(rest), [0.0, 0.25, 1.0])
    assert compare.is_chain(np.array([[1, 2], [0, 1]]), 3)
    assert not compare.is_chain(np.array([[0, 2], [0, 1]]), 3)  # a star, not a path
    assert not compare.is_chain(np.array([[0, 1]]), 3)


def test_interpolate_in_time_is_exact_for_linear_motion_and_refuses_extrapolation():
    time = np.linspace(0.0, 1.0, 11)
    values = time[:, None, None] * np.array([[[1.0, 2.0, 3.0]]]) + 0.5
    at = np.array([0.0, 0.33, 0.999, 1.0])
    np.testing.assert_allclose(compare.interpolate_in_time(time, values, at),
                               at[:, None, None] * np.array([[[1.0, 2.0, 3.0]]]) + 0.5,
                               rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="outside"):
        compare.interpolate_in_time(time, values, np.array([1.5]))


# -- distances ----------------------------------------------------------------------------------
def test_edge_length_change_is_zero_for_rigid_motion_and_the_strain_for_a_stretch():
    rest = straight(8)
    edges = np.column_stack([np.arange(7), np.arange(1, 8)])
    turned = rest @ rotation_z(1.3).T + [0.1, -0.2, 0.3]
    stretched = 1.1 * rest
    change = compare.edge_length_change(np.stack([rest, turned, stretched]), edges)
    np.testing.assert_allclose(change, [0.0, 0.0, 0.1], rtol=0, atol=1e-14)


def test_static_metrics_measure_a_known_offset_by_arc_length():
    # A run of 9 nodes against a 201-point reference of the same straight rod moved by
    # d along z: both errors are d / L exactly (resampling a straight line is exact).
    length, offset = 0.2, 0.004
    run = np.stack([straight(9), straight(9)])
    reference = straight(201) + [0.0, 0.0, offset]
    result = compare.static_metrics(run, reference, length=length)
    assert result["settled_tip_error"] == pytest.approx(offset / length, rel=1e-12)
    assert result["centreline_rms_error"] == pytest.approx(offset / length, rel=1e-12)


def test_trajectory_metrics_of_a_rigidly_turning_rod_against_a_finer_reference():
    # Reference: 41 nodes, 1001 frames; run: 11 nodes, 31 frames of the same rigid turn
    # theta(t) = 0.5 t, so the reference interpolated in space is exact and in time off by
    # at most the sagitta of the tip's arc between reference frames, L (0.5 dt_ref)^2 / 8
    # = 3.1e-8 L.
    length = 0.2
    ref_time = np.linspace(0.0, 1.0, 1001)
    run_time = np.linspace(0.0, 1.0, 31)
    ref = np.stack([straight(41) @ rotation_z(0.5 * t).T for t in ref_time])
    run = np.stack([straight(11) @ rotation_z(0.5 * t).T for t in run_time])
    exact = compare.trajectory_metrics(run_time, run, ref_time, ref, length=length, chain=True)
    assert exact["tip_rms_error"] < 3.2e-8
    assert exact["centreline_rms_time_error"] < 3.2e-8
    # Lagging the run by a constant angle a: the tip is 2 sin(a / 2) L away at every frame,
    # the centreline RMS over the arc is that times RMS of s / L on 11 even points.
    lag = 0.01
    late = np.stack([straight(11) @ rotation_z(0.5 * t - lag).T for t in run_time])
    result = compare.trajectory_metrics(run_time, late, ref_time, ref, length=length,
                                        chain=True)
    chord = 2.0 * math.sin(lag / 2.0)
    assert result["settled_tip_error"] == pytest.approx(chord, rel=1e-6)
    assert result["tip_rms_error"] == pytest.approx(chord, rel=1e-6)
    rms_s = math.sqrt(np.mean(np.linspace(0.0, 1.0, 11) ** 2))
    assert result["centreline_rms_error"] == pytest.approx(chord * rms_s, rel=1e-6)


def test_trajectory_metrics_refuse_unmatched_graphs():
    time = np.array([0.0, 1.0])
    with pytest.raises(ValueError, match="nodes"):
        compare.trajectory_metrics(time, np.zeros((2, 5, 3)), time, np.zeros((2, 6, 3)),
                                   length=1.0, chain=False)


# -- frequency -----------------------------------------------------------------------------------
@pytest.mark.parametrize("phase", [0.0, 0.7, 2.9])
def test_dominant_frequency_of_a_sampled_sine(phase):
    # 1.4 Hz sampled at 30 Hz for 5 s, about a non-zero mean, along an oblique direction.
    # Linear interpolation puts each crossing off by at most (w dt)^3 / (6 w) ~ 5e-4 s, and
    # the estimate spans ~6 periods (4.3 s): relative error below 2 * 5e-4 / 4.3 ~ 2.3e-4.
    frequency = 1.4
    time = np.arange(151) / 30.0
    direction = np.array([0.3, -0.9, 0.3]) / np.linalg.norm([0.3, -0.9, 0.3])
    signal = (0.02 * np.sin(2 * math.pi * frequency * time + phase))[:, None] * direction
    estimate = compare.dominant_frequency(time, signal + [0.1, 0.2, -0.3])
    assert estimate == pytest.approx(frequency, rel=2.5e-4)


def test_dominant_frequency_of_a_signal_that_does_not_oscillate_is_nan():
    time = np.linspace(0.0, 1.0, 50)
    assert math.isnan(compare.dominant_frequency(time, time**2))


# -- energy ------------------------------------------------------------------------------
def test_energy_excess_sees_energy_made_from_nothing():
    t = np.linspace(0.0, 1.0, 101)
    work = 2.0 * t  # J put in
    damped = compare.energy_excess(1.0 + 0.9 * work, work)  # start 1 J, 10% dissipated
    assert damped.excess <= 1e-15
    pumped = compare.energy_excess(1.0 + work + 0.01 * t, work)
    assert pumped.excess == pytest.approx(0.01, rel=1e-12)
    assert pumped.relative_excess == pytest.approx(0.01 / (3.01 + 2.0), rel=1e-12)


def test_point_load_work_of_a_force_and_a_torque_about_a_fixed_axis():
    positions = np.zeros((3, 2, 3))
    positions[:, 1, 1] = [0.0, -0.1, -0.3]
    rotations = np.zeros((3, 2, 3))
    rotations[:, 1, 0] = [0.0, 1.0, 4.0]
    work = compare.point_load_work(positions, rotations, np.array([1]),
                                   np.array([[0.0, -2.0, 0.0]]), np.array([[0.5, 0.0, 0.0]]))
    np.testing.assert_allclose(work, [0.0, 0.2 + 0.5, 0.6 + 2.0], rtol=1e-12)


def test_torque_work_counts_whole_turns_of_rotation_vectors_stored_within_pi():
    """A node turning 10 turns about an oblique axis, stored as the rotation vectors of its
    frames (at most pi, as modal_chain stores them): the torque's work is T . axis times
    the whole accumulated angle, 20 pi T, not that modulo 2 pi."""
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    angle = np.linspace(0.0, 20.0 * np.pi, 401)  # 0.157 rad a frame
    wrapped = np.angle(np.exp(1j * angle))  # in (-pi, pi]
    rotations = np.zeros((angle.size, 1, 3))
    rotations[:, 0] = wrapped[:, None] * axis
    assert np.abs(rotations).max() <= np.pi
    torque = np.array([[0.3, -0.2, 0.1]])
    work = compare.point_load_work(np.zeros((angle.size, 1, 3)), rotations, np.array([0]),
                                   np.zeros((1, 3)), torque)
    np.testing.assert_allclose(work, angle * float(torque[0] @ axis), rtol=0, atol=1e-12)


def test_torque_work_counts_whole_turns_along_the_rod_when_frames_turn_far():
    """A clamped rod of 41 nodes twisted uniformly to 10 turns at its tip, its stored
    frames turning the tip by 4.2 rad each (more than time can unwrap): along the rod,
    neighbours 1.6 rad apart, the tip's accumulated angle is whole, and the torque's work
    T . axis times it."""
    axis = np.array([1.0, 0.0, 0.0])
    tip_angle = np.linspace(0.0, 20.0 * np.pi, 16)  # 4.19 rad a frame
    share = np.linspace(0.0, 1.0, 41)  # the twist grows along the rod
    wrapped = np.angle(np.exp(1j * tip_angle[:, None] * share[None, :]))
    rotations = wrapped[:, :, None] * axis
    torque = np.array([[0.3, 0.0, 0.0]])
    positions = np.zeros((tip_angle.size, 41, 3))
    work = compare.point_load_work(positions, rotations, np.array([40]), np.zeros((1, 3)),
                                   torque, path=np.arange(41))
    np.testing.assert_allclose(work, 0.3 * tip_angle, rtol=0, atol=1e-12)
    in_time = compare.point_load_work(positions, rotations, np.array([40]), np.zeros((1, 3)),
                                      torque)
    assert abs(in_time[-1] - 0.3 * tip_angle[-1]) > 1.0  # time alone cannot count them


# -- the command -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rod(tmp_path_factory):
    """The paper rod: graph and 8 modes, built with the real commands."""
    folder = tmp_path_factory.mktemp("rod")
    structure = ROOT / "configs" / "structures" / "paper_rod.yaml"
    graph, modes = folder / "graph.h5", folder / "modes.h5"
    assert cli(["build", "--config", str(structure), "-o", str(graph)]) == 0
    assert cli(["modes", str(graph), "--config", str(structure), "-o", str(modes)]) == 0
    return folder, graph, modes


def run(rod, name: str, text: str) -> Path:
    folder, graph, modes = rod
    scenario = folder / f"{name}.yaml"
    scenario.write_text(text)
    output = folder / f"{name}.h5"
    assert cli(["run", str(scenario), "--graph", str(graph), "--modes", str(modes),
                "-o", str(output)]) == 0
    return output


def test_compare_beam_frequency_of_a_first_mode_vibration(rod, tmp_path, capsys):
    # linear_modal steps each mode exactly, so a small vibration started in the first
    # mode's shape swings at the 32-node model's first frequency, which the Hermite
    # elements put within ~1e-6 of the continuum 1.3990 Hz; the zero-crossing estimate at
    # 30 Hz sampling over 5 s is good to 2.5e-4 (see the sine test above).
    import sys

    sys.path.insert(0, str(ROOT / "pipelines"))
    from report_common import mode_velocity_block

    trajectory = run(rod, "vibration", "method: linear_modal\n"
                     "time: {dt: 0.03333333333333333, steps: 150}\n"
                     + mode_velocity_block(32, 0.002) + "\n")
    report = tmp_path / "vibration.json"
    assert cli(["compare", str(trajectory), "--reference", "beam", "--graph", str(rod[1]),
                "--json", str(report)]) == 0
    result = json.loads(report.read_text())
    assert result["reference_kind"] == "beam_frequency"
    assert result["reference_frequency_hz"] == pytest.approx(1.3990, abs=1e-4)
    assert abs(result["frequency_error"]) < 2.5e-4
    assert "frequency error" in capsys.readouterr().out


def test_compare_elastica_and_trajectory_on_a_real_run(rod, tmp_path):
    gravity = ("loads: {gravity: [0.0, -9.8, 0.0]}\ndamping: {mass: 2.0}\n"
               "time: {dt: 0.03333333333333333, steps: 60}\n")
    linear = run(rod, "linear", gravity + "method: linear_modal\n")
    warped = run(rod, "warped", gravity + "method: modal_warping\n")
    report = tmp_path / "elastica.json"
    assert cli(["compare", str(linear), "--reference", "elastica", "--graph", str(rod[1]),
                "--json", str(report)]) == 0
    result = json.loads(report.read_text())
    # After 2 s the linear rod is still swinging about its static tip, which lies below
    # the elastica's by tens of per cent of L (the linear model's known error).
    assert 0.1 < result["settled_tip_error"] < 1.0
    assert result["edge_length_change_max"] > 0.05  # linear displacements stretch the rod
    assert result["wall_per_simulated_s"] == pytest.approx(result["wall_time_s"] / 2.0)
    # Against itself every error is zero; against the warped run it is not.
    assert cli(["compare", str(linear), "--reference", str(linear), "--graph", str(rod[1]),
                "--json", str(report)]) == 0
    assert json.loads(report.read_text())["tip_rms_error"] == 0.0
    assert cli(["compare", str(linear), "--reference", str(warped), "--graph", str(rod[1]),
                "--json", str(report)]) == 0
    assert json.loads(report.read_text())["tip_rms_error"] > 0.01


def test_compare_refuses_what_it_cannot_measure(rod, tmp_path, capsys):
    torque = run(rod, "bent", "loads: {point: [{nodes: [31], torque: [0.0, 0.0, 0.001]}]}\n"
                 "time: {dt: 0.03333333333333333, steps: 3}\n")
    code = cli(["compare", str(torque), "--reference", "elastica", "--graph", str(rod[1])])
    assert code == 2
    message = capsys.readouterr().err.strip()
    assert message.count("\n") == 0 and "not a planar cantilever" in message
    assert cli(["compare", str(torque), "--reference", "beam", "--graph", str(rod[1])]) == 2
    assert cli(["compare", str(torque), "--reference", str(tmp_path / "none.h5"),
                "--graph", str(rod[1])]) == 2
    assert not (tmp_path / "out.json").exists()


# -- graphs, node by node -----------------------------------------------------------------------
def test_node_metrics_of_a_known_offset_and_a_known_turn():
    """A square of 4 nodes (diagonal sqrt(2) m) whose reference moves node 3 by 0.5 m along
    z at a constant rate over 1 s; the run is the reference plus 0.01 m on node 2 along x
    from t = 0.5 s, and its node frames differ from the reference's by 0.1 rad about z at
    node 1. Settled: largest distance 0.01 m (over U = 0.5 m: 0.02; over D: 0.01 / sqrt 2),
    RMS over the 4 nodes 0.005 m; over time the per-frame largest distance is 0 for t < 0.5
    and 0.01 after, so its RMS over the 11 frames is 0.01 sqrt(6 / 11) (six frames)."""
    rest = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0], [0.0, 1.0, 0]])
    time = np.linspace(0.0, 1.0, 11)
    reference = np.repeat(rest[None], time.size, axis=0)
    reference[:, 3, 2] = 0.5 * time
    run = reference.copy()
    run[time >= 0.5 - 1e-12, 2, 0] += 0.01
    turned = np.zeros_like(run)
    turned[:, 1, 2] = 0.1
    result = compare.node_metrics(time, run, time, reference, rotations=turned,
                                  reference_rotations=np.zeros_like(run))
    assert result["reference_displacement_max_m"] == pytest.approx(0.5, rel=1e-14)
    assert result["node_error_max_displacement"] == pytest.approx(0.02, rel=1e-12)
    assert result["node_error_max_diagonal"] == pytest.approx(0.01 / math.sqrt(2), rel=1e-12)
    assert result["node_error_rms_diagonal"] == pytest.approx(0.005 / math.sqrt(2), rel=1e-12)
    assert result["node_error_time_rms_displacement"] == pytest.approx(
        0.01 * math.sqrt(6 / 11) / 0.5, rel=1e-12)
    assert result["rotation_error_max_rad"] == pytest.approx(0.1, rel=1e-9)
    with pytest.raises(ValueError, match="same graph"):
        compare.node_metrics(time, run[:, :3], time, reference)


def test_rotation_angle_is_branch_free():
    """2 pi about an axis is the identity: the angle between it and no turn is 0."""
    full_turn = np.array([[0.0, 0.0, 2 * math.pi]])
    assert compare.rotation_angle(full_turn, np.zeros((1, 3)))[0] == pytest.approx(0, abs=1e-7)
    assert compare.rotation_angle(np.array([[0.3, 0, 0]]),
                                  np.array([[-0.2, 0, 0]]))[0] == pytest.approx(0.5, rel=1e-12)
