"""``rodsim run`` end to end: the trajectory layout, exit codes, divergence, supports."""

import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from rodsim.cli import main
from rodsim.storage.trajectory_file import read_trajectory

ROOT = Path(__file__).parent.parent
STRUCTURE = ROOT / "configs" / "structures" / "paper_rod.yaml"


@pytest.fixture(scope="module")
def rod(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rod")
    graph, modes = folder / "rod.graph.h5", folder / "rod.modes.h5"
    assert main(["build", "--config", str(STRUCTURE), "-o", str(graph)]) == 0
    assert main(["modes", str(graph), "--config", str(STRUCTURE), "-o", str(modes)]) == 0
    return graph, modes


def _run(tmp_path, rod, text, name="traj.h5"):
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(textwrap.dedent(text))
    output = tmp_path / name
    code = main(["run", str(scenario), "--graph", str(rod[0]), "--modes", str(rod[1]),
                 "-o", str(output)])
    return code, output


SHORT = """
    loads: {gravity: [0, -9.8, 0]}
    damping: {mass: 2.0}
    time: {dt: 0.0333333333333333, steps: 30}
    method: METHOD
    output: {every: 3, fields: [position, rotation, velocity]}
    """


@pytest.mark.parametrize("method", ["modal_warping", "modal_warping_edges",
                                    "modal_warping_explicit", "linear_modal", "linear_full"])
def test_trajectory_has_the_spec_layout(tmp_path, rod, method, capsys):
    code, output = _run(tmp_path, rod, SHORT.replace("METHOD", method))
    assert code == 0
    assert f"30 steps of {method}" in capsys.readouterr().out
    trajectory = read_trajectory(output)
    attributes = trajectory.attributes
    assert attributes["method"] == method and attributes["steps"] == 30
    assert attributes["mode_count"] == (0 if method == "linear_full" else 8)
    assert attributes["dt"] == pytest.approx(1 / 30) and attributes["complete"]
    assert attributes["wall_time_s"] > 0 and "graph_digest" in attributes
    # The loop's thread time: one thread, so never more than its wall time (the clocks'
    # resolution aside).
    assert 0 < attributes["cpu_time_s"] <= attributes["wall_time_s"] + 1e-3
    np.testing.assert_allclose(trajectory.time, np.arange(11) * 0.1, atol=1e-12)
    assert trajectory.node_position.shape == (11, 32, 3)
    assert trajectory.node_rotation.shape == (11, 32, 3)
    assert trajectory.node_velocity.shape == (11, 32, 3)
    assert set(trajectory.energy) == {"kinetic", "strain", "gravity", "work"}
    np.testing.assert_allclose(trajectory.node_position[0, :, 0], np.linspace(0, 0.2, 32))
    assert trajectory.node_position[-1, -1, 1] < -0.01  # it fell
    np.testing.assert_allclose(trajectory.node_position[:, 0], 0.0, atol=1e-15)  # clamped


def test_bad_scenario_exits_2_and_writes_nothing(tmp_path, rod, capsys):
    code, output = _run(tmp_path, rod, SHORT.replace("METHOD", "modal_wraping"))
    assert code == 2 and not output.exists()
    assert "scenario.yaml: method: must be one of" in capsys.readouterr().err


def test_load_on_a_missing_node_names_the_key(tmp_path, rod, capsys):
    code, output = _run(tmp_path, rod, """
        loads: {point: [{nodes: [40], force: [0, -1, 0]}]}
        time: {dt: 0.01, steps: 3}
        """)
    assert code == 2 and not output.exists()
    error = capsys.readouterr().err
    assert "loads.point[0]: nodes: node 40 out of range (32 nodes)" in error


def test_divergence_stops_with_exit_1_and_keeps_the_frames(tmp_path, rod, capsys):
    """A force of 1e200 N overflows to inf in a few steps: exit 1, the message names the
    step, the time and a node, and the frames stored before are kept, marked incomplete."""
    code, output = _run(tmp_path, rod, """
        loads: {point: [{nodes: [31], force: [0, -1.0e200, 0], profile: {ramp: {start: 0.05,
                 duration: 0.1}}}]}
        time: {dt: 0.01, steps: 50}
        method: linear_modal
        checks: {energy_factor: 1.0e300}
        """)
    assert code == 1
    error = capsys.readouterr().err
    assert "simulation failed" in error and "at step" in error and "worst node" in error
    with h5py.File(output) as h5:
        assert not h5.attrs["complete"] and h5.attrs["status"].startswith("diverged")
        assert h5["time"].shape[0] >= 5
        assert np.isfinite(h5["node/position"][0]).all()


def test_runaway_energy_is_caught(tmp_path, rod, capsys):
    """With the energy limit set absurdly low the check must fire at its first look."""
    code, output = _run(tmp_path, rod, """
        loads: {gravity: [0, -9.8, 0]}
        time: {dt: 0.01, steps: 40}
        checks: {energy_factor: 1.0e-9}
        """)
    assert code == 1 and "energy ran away" in capsys.readouterr().err
    assert not read_trajectory(output).complete


def test_moving_support_turns_the_clamp_in_the_world(tmp_path, rod):
    """Node 0 is clamped to a support turning about y through the origin at 1 rad/s: in
    the stored world frame its rotation vector is (0, t, 0) and its position stays 0."""
    code, output = _run(tmp_path, rod, """
        loads: {gravity: [0, -9.8, 0]}
        support: {rotation: {axis: [0, 1, 0], rate: 1.0, center: [0, 0, 0]}}
        initial: {velocity: [{angular_velocity: [0, 1.0, 0], center: [0, 0, 0]}]}
        damping: {mass: 2.0}
        time: {dt: 0.0333333333333333, steps: 30}
        """)
    assert code == 0
    trajectory = read_trajectory(output)
    expected = np.zeros((trajectory.frame_count, 3))
    expected[:, 1] = trajectory.time
    np.testing.assert_allclose(trajectory.node_rotation[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(trajectory.node_position[:, 0], 0.0, atol=1e-15)
    # the free end swings round with it: after 1 s it is near (cos 1, ., -sin 1) * 0.2
    tip = trajectory.node_position[-1, -1]
    assert np.dot(tip[[0, 2]], [np.cos(1.0), -np.sin(1.0)]) > 0.1
