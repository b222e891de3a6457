"""``initial.rotation``: a run started from the turned rest shape (issue 20's pinned
pendulum start angle), checked against the exact large-amplitude pendulum, and the
starts the constraints cannot hold refused before anything runs."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rodsim.cli import main as cli
from rodsim.reference import pendulum
from rodsim.storage.trajectory_file import read_trajectory

LENGTH = 0.2  # m
DT = 0.002  # s
# E = 2 GPa: the rod's first flexible mode is 70 times faster than its swing, so it swings
# as the rigid rod of rodsim.reference.pendulum.
STRUCTURE = """\
geometry:
  line: {start: [0.0, 0.0, 0.0], end: [0.2, 0.0, 0.0], nodes: 9}
section: {shape: circle, diameter: 0.004}
material: {density: 1100.0, youngs_modulus: 2.0e9, poisson_ratio: 0.3}
constraints:
  - {nodes: [0], fix: FIX}
modes: {count: 4}
"""


def _graph(folder, fix="position"):
    structure = folder / f"rod_{fix}.yaml"
    structure.write_text(STRUCTURE.replace("FIX", fix))
    graph = folder / f"rod_{fix}.h5"
    assert cli(["build", "--config", str(structure), "-o", str(graph)]) == 0
    return graph


def _scenario(folder, *, angle: float, method="nonlinear_full", center="[0.0, 0.0, 0.0]",
              duration=0.9, name="scenario.yaml"):
    path = folder / name
    path.write_text(textwrap.dedent(f"""\
        loads: {{gravity: [0.0, -9.8, 0.0]}}
        time: {{dt: {DT}, duration: {duration}}}
        method: {method}
        solver: {{spectral_radius: 1.0}}
        initial:
          rotation: {{axis: [0.0, 0.0, 1.0], angle: {angle!r}, center: {center}}}
        output: {{every: 1, fields: [position], energy: false}}
        """))
    return path


@pytest.mark.parametrize("degrees", [60.0, 120.0])
def test_a_pendulum_released_from_a_turned_start_keeps_the_exact_period(tmp_path, degrees):
    """The rod pinned at its end, lying along +x at rest (90 degrees from the downward
    vertical), turned about z so that it starts at 60 or 120 degrees and released from
    rest: the tip angle's two crossings of the vertical are half the exact period apart
    (the elliptic integral's 1.0732 and 1.3729 times the small-angle period), within
    0.1%, and the pin stays put. The start frame is the turned shape itself."""
    graph = _graph(tmp_path)
    turn = math.radians(degrees - 90.0)
    output = tmp_path / "swing.h5"
    assert cli(["run", str(_scenario(tmp_path, angle=turn)), "--graph", str(graph),
                "-o", str(output)]) == 0
    run = read_trajectory(output)
    tip = run.node_position[:, -1]
    angle = np.arctan2(tip[:, 0], -tip[:, 1])  # from the downward vertical
    assert angle[0] == pytest.approx(math.radians(degrees), abs=1e-12)
    cross = np.flatnonzero(np.sign(angle[:-1]) != np.sign(angle[1:]))
    times = run.time[cross] + DT * angle[cross] / (angle[cross] - angle[cross + 1])
    assert times.size == 2  # down through the vertical, and back
    expected = pendulum.period(LENGTH, math.radians(degrees), gravity=9.8)
    assert 2.0 * (times[1] - times[0]) == pytest.approx(expected, rel=1e-3)
    assert np.abs(run.node_position[:, 0]).max() == 0.0  # the pin


@pytest.mark.parametrize("case, message", [
    ({"method": "modal_warping"}, "method modal_warping starts from the rest shape"),
    ({"fix": "all"}, "node 0 has fixed rotations (clamped)"),
    ({"center": "[0.05, 0.0, 0.0]"}, "the start moves fixed node 0 by"),
])
def test_starts_the_model_cannot_hold_are_refused_with_one_line(tmp_path, capsys, case,
                                                                message):
    """Exit 2 and one line naming initial.rotation and the fix; no output written."""
    graph = _graph(tmp_path, case.get("fix", "position"))
    modes = []
    if case.get("method", "nonlinear_full") != "nonlinear_full":
        structure = tmp_path / "rod_position.yaml"
        modes_path = tmp_path / "modes.h5"
        assert cli(["modes", str(graph), "--config", str(structure), "-o",
                    str(modes_path)]) == 0
        modes = ["--modes", str(modes_path)]
    scenario = _scenario(tmp_path, angle=0.5, method=case.get("method", "nonlinear_full"),
                         center=case.get("center", "[0.0, 0.0, 0.0]"))
    capsys.readouterr()
    output = tmp_path / "out.h5"
    assert cli(["run", str(scenario), "--graph", str(graph), *modes, "-o", str(output)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "initial.rotation" in error[0] and message in error[0]
    assert not output.exists()


PAPER_ROD = Path(__file__).resolve().parents[1] / "configs" / "structures" / "paper_rod.yaml"


def test_a_run_restarted_from_a_settled_state_stays_there(tmp_path, capsys):
    """The paper rod's static equilibrium under 9.8 m/s^2 (nonlinear_full, analysis:
    static: the tip 0.56 L down, far from rest), then 100 steps of dynamics at dt = 1/30
    started from its last frame (``initial.from``): no node moves more than 1e-9 L. A
    frame of another graph is refused with one line."""
    graph = tmp_path / "paper.h5"
    assert cli(["build", "--config", str(PAPER_ROD), "-o", str(graph)]) == 0
    static = tmp_path / "static.yaml"
    static.write_text("loads: {gravity: [0.0, -9.8, 0.0]}\nmethod: nonlinear_full\n"
                      "analysis: static\noutput: {fields: [position, rotation]}\n")
    settled = tmp_path / "settled.h5"
    assert cli(["run", str(static), "--graph", str(graph), "-o", str(settled)]) == 0
    start = read_trajectory(settled).node_position[-1]
    assert -start[-1, 1] > 0.5 * LENGTH  # far from the rest shape
    restart = tmp_path / "restart.yaml"
    restart.write_text("loads: {gravity: [0.0, -9.8, 0.0]}\nmethod: nonlinear_full\n"
                       "time: {dt: 0.0333333333333333, steps: 100}\n"
                       "initial: {from: {file: settled.h5}}\n"
                       "output: {every: 1, fields: [position], energy: false}\n")
    output = tmp_path / "restart.h5"
    assert cli(["run", str(restart), "--graph", str(graph), "-o", str(output)]) == 0
    positions = read_trajectory(output).node_position
    np.testing.assert_allclose(positions[0], start, rtol=0, atol=1e-15)
    assert np.abs(positions - start).max() <= 1e-9 * LENGTH
    other = _graph(tmp_path)  # the 9-node rod
    capsys.readouterr()
    refused = tmp_path / "refused.h5"
    assert cli(["run", str(restart), "--graph", str(other), "-o", str(refused)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "initial.from" in error[0] and "another graph" in error[0]
    assert not refused.exists()


@pytest.mark.parametrize("method", ["modal_warping", "linear_modal"])
def test_a_modal_run_restarted_from_its_own_settled_state_stays_there(tmp_path, capsys,
                                                                      method):
    """The paper rod settled under 9.8 m/s^2 by 40 s of heavily damped steps (mass damping
    4/s: e^-160 of the fall is left), then restarted from its last stored frame with the
    same modes: 100 steps move no node more than 1e-9 L. The amplitudes come back from
    the stored rotations (w = Psi q). A frame of nonlinear_full, a shape no 8 modes make,
    is refused with one line."""
    graph, modes = tmp_path / "paper.h5", tmp_path / "modes.h5"
    assert cli(["build", "--config", str(PAPER_ROD), "-o", str(graph)]) == 0
    assert cli(["modes", str(graph), "--config", str(PAPER_ROD), "-o", str(modes)]) == 0
    # modal_warping's Newton tolerance tightened from 1e-8: at 1e-8 the settled state
    # itself is only that close to equilibrium, and the restart moved 8e-9 L.
    common = ("loads: {gravity: [0.0, -9.8, 0.0]}\ndamping: {mass: 4.0}\n"
              "solver: {tolerance: 1.0e-12}\n"
              f"method: {method}\noutput: {{every: 1, fields: [position, rotation]}}\n")
    settle = tmp_path / "settle.yaml"
    settle.write_text(common + "time: {dt: 0.0333333333333333, steps: 1200}\n")
    settled = tmp_path / "settled.h5"
    run = ["--graph", str(graph), "--modes", str(modes)]
    assert cli(["run", str(settle), *run, "-o", str(settled)]) == 0
    start = read_trajectory(settled).node_position[-1]
    restart = tmp_path / "restart.yaml"
    restart.write_text(common + "time: {dt: 0.0333333333333333, steps: 100}\n"
                       "initial: {from: {file: settled.h5}}\n")
    output = tmp_path / "restart.h5"
    assert cli(["run", str(restart), *run, "-o", str(output)]) == 0
    positions = read_trajectory(output).node_position
    assert np.abs(positions - start).max() <= 1e-9 * LENGTH
    full = tmp_path / "full.yaml"
    full.write_text(common.replace(method, "nonlinear_full")
                    + "time: {dt: 0.0333333333333333, steps: 3}\n")
    assert cli(["run", str(full), "--graph", str(graph), "-o", str(tmp_path / "full.h5")]) == 0
    restart.write_text(restart.read_text().replace("settled.h5", "full.h5"))
    capsys.readouterr()
    assert cli(["run", str(restart), *run, "-o", str(tmp_path / "refused.h5")]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "from every shape of these 8 modes" in error[0]
    assert not (tmp_path / "refused.h5").exists()


def test_compare_names_the_scenario_it_needs_when_a_start_file_is_relative(tmp_path, capsys):
    """``rodsim compare`` reads a run's scenario back from the trajectory, away from the
    folder its ``initial.from`` file is relative to: one line saying to pass --config, and
    with --config the comparison runs."""
    graph = _graph(tmp_path)
    first, scenario = tmp_path / "first.h5", _scenario(tmp_path, angle=0.3, duration=0.02)
    scenario.write_text(scenario.read_text().replace("[position]", "[position, rotation]"))
    assert cli(["run", str(scenario), "--graph", str(graph), "-o", str(first)]) == 0
    restart = tmp_path / "restart.yaml"
    restart.write_text(f"loads: {{gravity: [0.0, -9.8, 0.0]}}\nmethod: nonlinear_full\n"
                       f"time: {{dt: {DT}, steps: 5}}\ninitial: {{from: {{file: first.h5}}}}\n"
                       "output: {every: 1, fields: [position, rotation], energy: false}\n")
    second = tmp_path / "second.h5"
    assert cli(["run", str(restart), "--graph", str(graph), "-o", str(second)]) == 0
    capsys.readouterr()
    compare = ["compare", str(second), "--reference", "full", "--graph", str(graph)]
    assert cli(compare) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "pass --config SCENARIO.yaml" in error[0]
    assert cli([*compare, "--config", str(restart)]) == 0


@pytest.mark.parametrize("case, message", [
    ("stored start, linear_full", "method linear_full starts from the rest shape"),
    ("moving support", "a posed start with a moving support is not supported"),
    ("no rotations stored", "stores no rotations"),
    ("frame out of range", "frame 7 is not in first.h5 (3 frames)"),
    ("static analysis", "a static analysis loads the rest shape"),
])
def test_stored_starts_the_run_cannot_take_are_refused_with_one_line(tmp_path, capsys, case,
                                                                      message):
    """Exit 2 and one line naming initial.from and the fix; no output written."""
    graph = _graph(tmp_path)
    first, scenario = tmp_path / "first.h5", _scenario(tmp_path, angle=0.3, duration=2 * DT)
    if case != "no rotations stored":
        scenario.write_text(scenario.read_text().replace("[position]", "[position, rotation]"))
    assert cli(["run", str(scenario), "--graph", str(graph), "-o", str(first)]) == 0
    frame = 7 if case == "frame out of range" else -1
    text = ("loads: {gravity: [0.0, -9.8, 0.0]}\n"
            f"method: {'linear_full' if 'linear_full' in case else 'nonlinear_full'}\n"
            f"initial: {{from: {{file: first.h5, frame: {frame}}}}}\n")
    if case == "static analysis":
        text += "analysis: static\n"
    else:
        text += f"time: {{dt: {DT}, steps: 2}}\n"
    if case == "moving support":
        text += "support: {translation: {velocity: [0.1, 0.0, 0.0]}}\n"
    restart = tmp_path / "restart.yaml"
    restart.write_text(text)
    arguments = ["run", str(restart), "--graph", str(graph), "-o", str(tmp_path / "out.h5")]
    if "linear_full" in case:
        modes = tmp_path / "modes.h5"
        assert cli(["modes", str(graph), "--config", str(tmp_path / "rod_position.yaml"),
                    "-o", str(modes)]) == 0
        arguments += ["--modes", str(modes)]
    capsys.readouterr()
    assert cli(arguments) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "initial" in error[0] and message in error[0], error
    assert not (tmp_path / "out.h5").exists()
