"""``rodsim render TRAJ.h5 --graph GRAPH.h5 [--config SCENARIO.yaml] -o VIDEO.mp4``."""

from __future__ import annotations

import argparse
import re
import sys

_EPILOG = """\
panels and ghosts:
  --also B.h5 [--also-graph GB.h5] adds a panel to the right showing B.h5 (on GB.h5, or
  on --graph when --also-graph is left out); repeat for more panels. All panels share
  one camera fitted to every trajectory, so they compare at the same scale. The first
  trajectory sets the clock; the others show their frame nearest in time.
  --ghost R.h5 [--ghost-graph GR.h5] overlays R.h5 translucently in the first panel,
  e.g. the rigid-only motion of a helix beside its elastic one.

examples:
  rodsim render rod.h5 --graph rod.graph.h5 --config g9.8.yaml -o rod.mp4
  rodsim render g4.9.h5 --graph rod.graph.h5 --also g9.8.h5 --also g19.6.h5 \\
      --label "g = 4.9" --label "g = 9.8" --label "g = 19.6" -o gravity.mp4
  rodsim render helix.h5 --graph helix.graph.h5 --ghost rigid.h5 -o helix.mp4

--size, --fps, --every, --mesh-rods, --no-floor, --no-shadows and --no-body override the
scenario's render: section, which also sets camera, background, colours and ghost_opacity
(README). A trajectory whose scenario gave support.body draws that body with the
support's motion, stored in the trajectory (a kinematic body: it does not touch the rods)."""


class _AddPanel(argparse.Action):
    """``--also TRAJ.h5``: append a panel; ``--also-graph`` then sets its graph."""

    def __call__(self, parser, namespace, values, option_string=None):
        panels = list(getattr(namespace, "also", None) or [])
        panels.append({"trajectory": values, "graph": None})
        namespace.also = panels


class _SetPanelGraph(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        panels = list(getattr(namespace, "also", None) or [])
        if not panels:
            raise argparse.ArgumentError(self, "must follow an --also TRAJ.h5")
        if panels[-1]["graph"] is not None:
            raise argparse.ArgumentError(self, f"given twice for --also {panels[-1]['trajectory']}")
        panels[-1] = {**panels[-1], "graph": values}
        namespace.also = panels


def _size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    return int(match[1]), int(match[2])


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 < value <= 240:
        raise argparse.ArgumentTypeError(f"must be in (0, 240], got {text}")
    return value


def _positive_int(text: str) -> int:
    if not text.strip().isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return int(text)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "render",
        help="draw off-screen frames and an MP4 of a trajectory",
        description="Render a trajectory off-screen (OpenGL via OSMesa, or EGL on a GPU) to\n"
        "an H.264 MP4 and optionally PNG frames: rods as tubes of their real section with\n"
        "a stripe that shows twist, meshes as shaded surfaces. Prints the time per frame.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("trajectory", metavar="TRAJ.h5", help="trajectory from 'rodsim run'")
    parser.add_argument("--graph", required=True, metavar="GRAPH.h5", help="rod graph")
    parser.add_argument("--config", metavar="SCENARIO.yaml",
                        help="scenario YAML whose render: section sets camera, size, colours")
    parser.add_argument("-o", "--output", required=True, metavar="VIDEO.mp4",
                        help="MP4 file to write")
    parser.add_argument("--frames-dir", metavar="DIR",
                        help="also write PNG frames frame_00000.png ... here (replaced whole)")
    parser.add_argument("--size", type=_size, metavar="WxH",
                        help="picture size in pixels, even numbers (default 640x480)")
    parser.add_argument("--fps", type=_positive_float, metavar="N",
                        help="video frame rate (default: real time)")
    parser.add_argument("--every", type=_positive_int, metavar="K",
                        help="draw every K-th stored frame (default 1)")
    parser.add_argument("--also", action=_AddPanel, metavar="TRAJ.h5",
                        help="another trajectory in a panel to the right (repeatable)")
    parser.add_argument("--also-graph", action=_SetPanelGraph, metavar="GRAPH.h5",
                        help="graph of the preceding --also (default --graph)")
    parser.add_argument("--ghost", metavar="TRAJ.h5",
                        help="a trajectory overlaid translucently in the first panel")
    parser.add_argument("--ghost-graph", metavar="GRAPH.h5",
                        help="graph of the --ghost trajectory (default --graph)")
    parser.add_argument("--label", action="append", metavar="TEXT",
                        help="caption of the next panel, left to right (repeatable; default: "
                        "file names when there are several panels)")
    parser.add_argument("--mesh-rods", action="store_true", default=None,
                        help="draw a mesh's rods as tubes over its surface")
    parser.add_argument("--no-floor", dest="floor", action="store_false", default=None,
                        help="draw no floor")
    parser.add_argument("--no-shadows", dest="shadows", action="store_false", default=None,
                        help="draw no shadows (faster)")
    parser.add_argument("--no-body", dest="body", action="store_false", default=None,
                        help="do not draw the moving support's body (support.body)")
    parser.set_defaults(handler=main, also=None)


def _settings(args, *, source: str | None, render_section):
    from rodsim.errors import InputError
    from rodsim.render.settings import check_size, parse_render_section

    settings = parse_render_section(render_section, source=source or "")
    changes = {}
    if args.size is not None:
        check_size(*args.size, where=lambda message: InputError(f"--size: {message}"))
        changes["width"], changes["height"] = args.size
    for name in ("fps", "every", "floor", "shadows", "mesh_rods", "body"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    return settings.replace(**changes)


def _scenario(path: str | None):
    """(render section or None, up direction): up is opposite to the scenario's gravity."""
    if path is None:
        return None, (0.0, 1.0, 0.0)
    from rodsim.config.scenario import load_scenario

    scenario = load_scenario(path)
    gravity = scenario.loads.gravity
    up = (0.0, 1.0, 0.0)
    if gravity is not None and any(gravity.acceleration):
        up = tuple(-float(g) for g in gravity.acceleration)
    return scenario.render, up


def main(args) -> int:
    from pathlib import Path

    from rodsim.errors import InputError
    from rodsim.render.sequence import Motion, Panel, render_video
    from rodsim.render.video import check_frames_dir
    from rodsim.storage.common import check_writable_output
    from rodsim.storage.graph_file import read_graph

    check_writable_output(args.output)
    if args.frames_dir is not None:
        check_frames_dir(args.frames_dir)
    if not str(args.output).lower().endswith(".mp4"):
        raise InputError(f"{args.output}: the video is H.264 in MP4; name it *.mp4")
    render_section, up = _scenario(args.config)
    settings = _settings(args, source=Path(args.config).name if args.config else None,
                         render_section=render_section)

    graphs: dict[str, object] = {}

    def graph(path: str):
        if path not in graphs:
            graphs[path] = read_graph(path)
        return graphs[path]

    if args.ghost_graph is not None and args.ghost is None:
        raise InputError("--ghost-graph needs --ghost TRAJ.h5")
    motions = [Motion(Path(args.trajectory), graph(args.graph))]
    motions += [Motion(Path(p["trajectory"]), graph(p["graph"] or args.graph))
                for p in (args.also or [])]
    labels = list(args.label or [])
    if len(labels) > len(motions):
        raise InputError(f"--label given {len(labels)} times for {len(motions)} panel(s); "
                         "give at most one per panel")
    if not labels and len(motions) > 1:
        labels = [m.trajectory.stem for m in motions]
    labels += [None] * (len(motions) - len(labels))
    ghost = (Motion(Path(args.ghost), graph(args.ghost_graph or args.graph))
             if args.ghost else None)
    panels = [Panel(motion=m, label=label, ghost=ghost if index == 0 else None)
              for index, (m, label) in enumerate(zip(motions, labels, strict=True))]
    if settings.width // len(panels) < 16:
        raise InputError(f"--size {settings.width}x{settings.height} is too narrow for "
                         f"{len(panels)} panels; make it wider")
    report = render_video(panels, settings, output=args.output, frames_dir=args.frames_dir,
                          up=up)
    print(f"rodsim render: {args.output}: {report.summary()}")
    for note in report.incomplete:
        print(f"rodsim render: note: {note} is incomplete; it shows the frames stored "
              "before its run stopped", file=sys.stderr)
    return 0
