"""support.body: the scenario key, the trajectory record and the drawn body (real frames)."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rodsim.cli import main as cli
from rodsim.config.scenario import load_scenario
from rodsim.errors import InputError
from rodsim.render.camera import Camera
from rodsim.render.sequence import Motion, Panel, render_video
from rodsim.render.settings import Colours
from rodsim.rotations import exp_map
from rodsim.scene.supports import stored_support, support_body, support_motion
from rodsim.storage.graph_file import write_graph
from rodsim.storage.support_record import SupportBody
from rodsim.storage.trajectory_file import TrajectoryWriter, open_trajectory, read_trajectory
from tests.test_render import PLAIN, line, needs_gl, png, rod_graph

SUPPORT = """\
time: {dt: 0.1, steps: 2}
support:
  rotation: {axis: [0, 0, 1], rate: 1.0, center: [0.01, 0, 0]}
"""


def scenario(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(SUPPORT + textwrap.indent(f"body: {body}\n", "  "))
    return path


TETRAHEDRON = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


# -- the scenario key -----------------------------------------------------------------------
def test_bodies_parse(tmp_path):
    sphere = load_scenario(scenario(tmp_path, "{sphere: {radius: 0.03, center: [0, 0, -0.03]}}"))
    assert sphere.support.body.kind == "sphere" and sphere.support.body.radius == 0.03
    assert sphere.support.body.center == (0.0, 0.0, -0.03)
    box = load_scenario(scenario(tmp_path, "{box: {size: [0.2, 0.1, 0.01]}}")).support.body
    assert (box.kind, box.size, box.center) == ("box", (0.2, 0.1, 0.01), (0.0, 0.0, 0.0))
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "t.obj").write_text(TETRAHEDRON)
    mesh = load_scenario(scenario(tmp_path, "{mesh: meshes/t.obj}")).support.body
    assert mesh.kind == "mesh" and Path(mesh.mesh) == (tmp_path / "meshes" / "t.obj").resolve()
    without = tmp_path / "plain.yaml"
    without.write_text(SUPPORT)
    assert load_scenario(without).support.body is None


@pytest.mark.parametrize("body, message", [
    ("{sphere: {radius: -1}}", "support.body.sphere.radius: must be > 0, got -1"),
    ("{sphere: {}}", "support.body.sphere.radius: missing required key"),
    ("{box: {size: [0.1, 0, 0.1]}}", "support.body.box.size: must be three positive"),
    ("{box: {size: [0.1, 0.1]}}", "support.body.box.size"),
    ("{cylinder: {radius: 1}}", "support.body: needs exactly one of sphere, box, mesh"),
    ("{sphere: {radius: 1}, box: {size: [1, 1, 1]}}", "needs exactly one of sphere, box, mesh"),
    ("{sphere: {radius: 1, centre: [0, 0, 0]}}", "did you mean 'center'"),
    ("{mesh: nothing.obj}", "support.body.mesh: no such file"),
    ("{mesh: part.stl}", "support.body.mesh: must be an OBJ or OFF file"),
    ("{mesh: bad.obj}", "support.body.mesh: bad.obj: line 3 (face 1): vertex index 9 out of range"),
    ("{mesh: lines.obj}", "support.body.mesh: lines.obj has no faces"),
])
def test_body_errors_name_the_key_and_exit_2(tmp_path, capsys, body, message):
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 9\n")
    (tmp_path / "lines.obj").write_text("v 0 0 0\nv 1 0 0\nl 1 2\n")
    path = scenario(tmp_path, body)
    with pytest.raises(InputError, match=re.escape(message)):
        load_scenario(path)
    code = cli(["run", str(path), "--graph", str(tmp_path / "g.h5"), "-o",
                str(tmp_path / "t.h5")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


# -- the trajectory record ------------------------------------------------------------------
def write_supported(path: Path, graph, body: SupportBody | None, poses, frames: int = 2):
    attributes = {"method": "test", "graph_digest": graph.digest(), "dt": 0.1}
    with TrajectoryWriter(path, node_count=graph.node_count, fields=("position",),
                          attributes=attributes, support=body or True) as writer:
        for frame in range(frames):
            writer.append(0.1 * frame, support=poses[frame], position=graph.node_position)
    return path


def test_stored_body_and_poses_round_trip(tmp_path):
    (tmp_path / "t.obj").write_text(TETRAHEDRON)
    graph = rod_graph(line([0.0, 0, 0], [0.1, 0, 0]))
    for text in ("{sphere: {radius: 0.03, center: [0, 0, -0.03]}}",
                 "{box: {size: [0.2, 0.1, 0.01], center: [1, 2, 3]}}", "{mesh: t.obj}"):
        config = load_scenario(scenario(tmp_path, text)).support
        motion = support_motion(config)
        body, pose = stored_support(config, motion)
        poses = [pose(0.0), pose(0.1)]
        read = read_trajectory(write_supported(tmp_path / "t.h5", graph, body, poses),
                               graph=graph).support
        assert read.body.kind == body.kind and read.body.radius == body.radius
        assert read.body.center == body.center and read.body.size == body.size
        if body.kind == "mesh":
            np.testing.assert_array_equal(read.body.vertices, np.loadtxt(
                TETRAHEDRON.splitlines()[:4], usecols=(1, 2, 3)))
            np.testing.assert_array_equal(read.body.triangles, body.triangles)
        np.testing.assert_array_equal(read.rotation, [p[0] for p in poses])
        np.testing.assert_array_equal(read.translation, [p[1] for p in poses])
        # the pose maps a point at rest where the motion puts it: Q (x - p) + p + d
        x0 = np.array([0.05, 0.02, 0.0])
        state = motion.state(0.1)
        np.testing.assert_allclose(read.rotation_matrices([1])[0] @ x0 + read.translation[1],
                                   state.to_world(x0[None])[0], atol=1e-15)
        with open_trajectory(tmp_path / "t.h5", graph=graph) as frames:
            assert frames.support.body.kind == body.kind


def test_a_trajectory_without_a_support_or_of_schema_1_reads_without_one(tmp_path):
    import h5py

    graph = rod_graph(line([0.0, 0, 0], [0.1, 0, 0]))
    attributes = {"method": "test", "graph_digest": graph.digest(), "dt": 0.1}
    with TrajectoryWriter(tmp_path / "t.h5", node_count=graph.node_count,
                          fields=("position",), attributes=attributes) as writer:
        writer.append(0.0, position=graph.node_position)
    assert read_trajectory(tmp_path / "t.h5").support is None
    # a schema-1 file (before /support) is still read; the seal covers the attributes, so
    # remake one from scratch the way schema 1 wrote it
    from rodsim.storage.common import seal, write_provenance

    old = tmp_path / "old.h5"
    with h5py.File(old, "w") as h5:
        write_provenance(h5, kind="trajectory", schema_version=1, **attributes)
        h5["time"] = np.zeros(1)
        h5["node/position"] = graph.node_position[None]
    seal(old)
    assert read_trajectory(old, graph=graph).support is None


def test_support_without_body_stores_the_pose(tmp_path):
    path = tmp_path / "plain.yaml"
    path.write_text(SUPPORT)
    config = load_scenario(path).support
    body, pose = stored_support(config, support_motion(config))
    assert body is True and support_body(None) is None
    graph = rod_graph(line([0.0, 0, 0], [0.1, 0, 0]))
    read = read_trajectory(write_supported(tmp_path / "t.h5", graph, None,
                                           [pose(0.0), pose(0.1)])).support
    assert read.body is None
    np.testing.assert_allclose(read.rotation[1], [0.0, 0.0, 0.1])


# -- the drawn body --------------------------------------------------------------------------
GREEN = (0.0, 1.0, 0.0)


def green(picture: np.ndarray) -> np.ndarray:
    """Pixels of the body's (lit) pure green: green clearly above red and blue."""
    rgb = picture.astype(int)
    return (rgb[..., 1] > 60) & (rgb[..., 1] > 2 * rgb[..., 0] + 20) & (
        rgb[..., 1] > 2 * rgb[..., 2] + 20)


@needs_gl
def test_sphere_body_is_drawn_at_its_pose_and_hidden_on_request(tmp_path):
    graph = rod_graph(line([-0.05, 0.04, 0], [0.05, 0.04, 0]), diameter=0.004)
    body = SupportBody(kind="sphere", radius=0.012, center=(-0.02, -0.01, 0.0))
    # frame 0 at rest; frame 1 turned a quarter turn about z (the sphere's tones turn)
    # and carried 0.04 m along +x
    shift = np.array([0.04, 0.0, 0.0])
    turn = np.array([0.0, 0.0, np.pi / 2])
    centre1 = np.asarray(body.center) + shift
    poses = [(np.zeros(3), np.zeros(3)), (turn, centre1 - exp_map(turn) @ body.center)]
    path = write_supported(tmp_path / "t.h5", graph, body, poses)
    settings = PLAIN.replace(colours=Colours(body=GREEN))
    camera = Camera(position=PLAIN.camera.position, target=PLAIN.camera.target,
                    up=PLAIN.camera.up, fov_deg=PLAIN.camera.fov_deg)
    render_video([Panel(Motion(path, graph))], settings, output=tmp_path / "a.mp4",
                 frames_dir=tmp_path / "a", show_progress=False)
    for frame, centre in ((0, np.asarray(body.center)), (1, centre1)):
        mask = green(png(tmp_path / "a" / f"frame_{frame:05d}.png"))
        (u, v), = camera.project(centre[None], width=160, height=120)[0]
        radius = 0.012 / 0.3 / np.tan(np.radians(15.0)) * 60.0  # projected radius, pixels
        rows, columns = np.nonzero(mask)
        assert mask.sum() > 0.6 * np.pi * radius ** 2, "the body is missing"
        assert mask[int(v), int(u)], "no body at its projected centre"
        assert abs(columns.mean() + 0.5 - u) < 1.5 and abs(rows.mean() + 0.5 - v) < 1.5
        assert np.all(np.hypot(columns + 0.5 - u, rows + 0.5 - v) < radius * 1.15 + 1)
    render_video([Panel(Motion(path, graph))], settings.replace(body=False),
                 output=tmp_path / "b.mp4", frames_dir=tmp_path / "b", show_progress=False)
    assert not green(png(tmp_path / "b" / "frame_00000.png")).any()


@needs_gl
def test_cli_draws_the_body_and_no_body_hides_it(tmp_path, capsys):
    graph = rod_graph(line([-0.05, 0.04, 0], [0.05, 0.04, 0]), diameter=0.004)
    write_graph(graph, tmp_path / "g.h5")
    body = SupportBody(kind="box", size=(0.03, 0.02, 0.02), center=(0.0, -0.01, 0.0))
    write_supported(tmp_path / "t.h5", graph, body, [(np.zeros(3), np.zeros(3))] * 2)
    config = tmp_path / "render.yaml"
    config.write_text("time: {dt: 0.1, steps: 1}\nrender:\n  colours: {body: '#00ff00'}\n"
                      "  camera: {position: [0, 0, 0.3], target: [0, 0, 0], up: [0, 1, 0]}\n"
                      "  floor: false\n")
    for extra, name in (([], "on"), (["--no-body"], "off")):
        code = cli(["render", str(tmp_path / "t.h5"), "--graph", str(tmp_path / "g.h5"),
                    "--config", str(config), "--size", "160x120", "-o",
                    str(tmp_path / f"{name}.mp4"), "--frames-dir", str(tmp_path / name),
                    *extra])
        assert code == 0, capsys.readouterr().err
    assert green(png(tmp_path / "on" / "frame_00000.png"))[50:80, 65:95].sum() > 200
    assert not green(png(tmp_path / "off" / "frame_00000.png")).any()
