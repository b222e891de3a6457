"""``rodsim compare TRAJ.h5 --reference elastica|beam|REF.h5 --graph GRAPH.h5 [--json FILE]``."""

from __future__ import annotations

import math

EPILOG = """references:
  elastica  the settled planar elastica of a clamped straight rod under gravity across it
            and/or a dead tip force (rodsim.reference.scene): settled tip error and
            centreline RMS, / L
  beam      linear Euler-Bernoulli formulas for a clamped straight rod: with no loads
            (a free vibration from an initial velocity) the first bending frequency,
            with only an axial tip torque the twist T L / (G J), with transverse loads
            the small-deflection shape
  REF.h5    another trajectory (a nonlinear_full run, a fine-dt run, a reference exported
            as one): on the same graph, node errors over the rest bounding-box diagonal D
            and over the reference's largest displacement U, settled and RMS over time,
            and the node frames' rotation error; for a single rod also tip and
            centreline errors and frequencies (node counts may differ: rest arc length)
  full      the same scenario run now with nonlinear_full (the geometrically exact full
            model) at the run's dt and frames, then compared as REF.h5; for a static run
            its static solve
always: the largest change of edge lengths |l/l0 - 1| and the tip's swing over the
last fifth of the run (0: settled). Errors are divided by the rod length L.
"""


def register(subparsers) -> None:
    import argparse

    parser = subparsers.add_parser(
        "compare",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        help="measure a trajectory's error against a reference",
        description="Compute error metrics of a trajectory against a reference and print "
        "them on one line, with the run's cost (wall time of its stepping loop per "
        "simulated second).",
    )
    parser.add_argument("trajectory", metavar="TRAJ.h5", help="trajectory from rodsim run")
    parser.add_argument("--reference", required=True, metavar="elastica|beam|full|REF.h5",
                        help="what to compare with (see below)")
    parser.add_argument("--graph", required=True, metavar="GRAPH.h5",
                        help="the rod graph the trajectory was run on")
    parser.add_argument("--config", metavar="SCENARIO.yaml",
                        help="scenario of the run (default: the text recorded in TRAJ.h5)")
    parser.add_argument("--json", metavar="FILE", help="also write every metric to FILE")
    parser.set_defaults(handler=main)


def _scenario(args, trajectory):
    from rodsim.config import load_scenario

    if args.config:
        return load_scenario(args.config)
    import tempfile
    from pathlib import Path

    from rodsim.errors import InputError

    text = trajectory.attributes.get("scenario_text", "")
    if not text:
        raise InputError(f"{args.trajectory}: records no scenario text; pass --config "
                         "SCENARIO.yaml")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"{Path(args.trajectory).stem}.scenario.yaml"
        path.write_text(text)
        try:
            return load_scenario(path)
        except InputError as error:  # files it names are relative to a folder not recorded
            raise InputError(f"{error} (read back from {args.trajectory}, away from the "
                             "files it names: pass --config SCENARIO.yaml)") from None


def _straight_cantilever(graph):
    """(unit axis (3,), length m) of a straight rod clamped at node 0 only, else None."""
    import numpy as np

    from rodsim.compare import is_chain

    rest = graph.node_position
    axis = rest[-1] - rest[0]
    length = float(np.linalg.norm(axis))
    expected = rest[0] + np.linspace(0.0, 1.0, graph.node_count)[:, None] * axis
    clamped = [graph.node_sets[c.node_set] for c in graph.constraints]
    if (not is_chain(graph.edge_nodes, graph.node_count)
            or not np.allclose(rest, expected, atol=1e-9 * length)
            or {c.fix for c in graph.constraints} != {"all"}
            or set(np.concatenate(clamped).tolist()) != {0}):
        return None
    return axis / length, length


def _beam_reference(graph, scenario, source: str):
    """("frequency", f1 Hz) | ("twist", (axis, angle rad)) | ("static", centreline (P, 3))."""
    import numpy as np

    from rodsim.errors import InputError
    from rodsim.fem.sections import section_properties
    from rodsim.reference import beam

    geometry = _straight_cantilever(graph)
    if geometry is None:
        raise InputError(f"{source}: --reference beam needs a straight rod clamped (fix: all) "
                         "at node 0 only; give a reference trajectory instead")
    axis, length = geometry
    section = section_properties(graph.section)
    material = graph.material
    if not np.isclose(section.second_moment_y, section.second_moment_z, rtol=1e-9):
        raise InputError(f"{source}: --reference beam needs a section with equal second "
                         "moments (circle, square); give a reference trajectory instead")
    bending = material.youngs_modulus * section.second_moment_z
    weight = material.density * section.area
    loads = scenario.loads
    gravity = np.zeros(3) if loads.gravity is None else np.asarray(loads.gravity.acceleration)
    tip = graph.node_count - 1
    force, torque = np.zeros(3), np.zeros(3)
    for point in loads.point:
        if point.selector.nodes != (tip,) or point.profile.kind != "constant":
            raise InputError(f"{source}: {point.key_path}: --reference beam takes only "
                             f"constant loads on the tip node {tip}")
        force += point.force
        torque += point.torque
    varying = loads.gravity is not None and loads.gravity.profile.kind != "constant"
    if varying or scenario.support is not None:
        raise InputError(f"{source}: --reference beam needs constant loads and a fixed "
                         "support")
    transverse = np.any(gravity - (gravity @ axis) * axis) or np.any(force - (force @ axis) * axis)
    if not np.any(gravity) and not np.any(force) and not np.any(torque):
        frequency = beam.bending_frequencies(1, length, bending, weight)[0]
        return "frequency", float(frequency)
    if not np.any(gravity) and not np.any(force) and np.allclose(
            torque, (torque @ axis) * axis, atol=1e-12 * np.linalg.norm(torque)):
        twist = float(torque @ axis) * length / (material.shear_modulus
                                                 * section.torsion_constant)
        return "twist", (axis, twist)
    if transverse and not np.any(torque) and abs(gravity @ axis) <= 1e-12 * np.linalg.norm(
            gravity) + 1e-300 and abs(force @ axis) <= 1e-12 * np.linalg.norm(force) + 1e-300:
        s = np.linspace(0.0, length, 201)
        centreline = graph.node_position[0] + s[:, None] * axis
        helper = np.eye(3)[np.argmin(np.abs(axis))]
        first = np.cross(axis, helper)
        first /= np.linalg.norm(first)
        for direction in (first, np.cross(axis, first)):
            shape = beam.cantilever_deflection(length, bending, tip_force=float(force @ direction),
                                               load_per_length=weight * float(gravity @ direction),
                                               points=201)
            centreline = centreline + shape.deflection[:, None] * direction
        return "static", centreline
    raise InputError(f"{source}: --reference beam takes no loads (free vibration), an axial "
                     "tip torque alone, or loads across the rod alone; give a reference "
                     "trajectory for other load cases")


def _full_reference(args, run, graph):
    """The run's scenario computed now by nonlinear_full, at the run's dt and frame spacing
    (its static solve for a static run), as an in-memory ``Trajectory``."""
    import dataclasses

    import numpy as np

    from rodsim.commands.run import build_model
    from rodsim.config.scenario import OutputConfig
    from rodsim.fem.assembly import assemble, fixed_dof_mask
    from rodsim.methods.registry import make_stepper
    from rodsim.scene.loads import build_loads, initial_velocity
    from rodsim.simulate import simulate
    from rodsim.storage.trajectory_file import Trajectory

    scenario = dataclasses.replace(
        _scenario(args, run), method="nonlinear_full",
        output=OutputConfig(every=int(run.attributes.get("every", 1) or 1),
                            fields=("position", "rotation"), energy=False))
    times, positions, rotations = [], [], []
    if scenario.analysis == "static":
        from rodsim.methods.nonlinear_full.static import solve_static

        motion = None
        if scenario.support is not None:
            from rodsim.scene.supports import support_motion

            motion = support_motion(scenario.support)
        path = solve_static(graph, loads=build_loads(scenario, graph, assemble(graph)[1]),
                            fixed_dof=fixed_dof_mask(graph), time=scenario.static.time,
                            motion=motion, increments=scenario.static.increments)
        steps = [(0.0, np.zeros(6 * graph.node_count))]
        steps += [(factor, state.q) for factor, state in path.steps]
        for factor, q in steps:
            q = q.reshape(-1, 6)
            times.append(factor)
            positions.append(graph.node_position + q[:, :3])
            rotations.append(q[:, 3:])
    else:
        stepper = make_stepper("nonlinear_full", build_model(scenario, graph, None))

        def keep(frame) -> None:
            times.append(frame.time)
            positions.append(frame.arrays["position"])
            rotations.append(frame.arrays["rotation"])

        simulate(stepper, stepper.initial_state(initial_velocity(scenario, graph)),
                 steps=scenario.time.steps, every=scenario.output.every,
                 fields=scenario.output.fields, energy=False, sink=keep,
                 progress_description="reference nonlinear_full")
    return Trajectory(time=np.array(times), node_position=np.array(positions),
                      node_rotation=np.array(rotations),
                      attributes={"method": "nonlinear_full", "complete": True})


def compare(args) -> dict:
    """Every metric of ``args.trajectory`` against ``args.reference``, as a flat dict."""
    import numpy as np

    from rodsim import compare as metrics
    from rodsim.errors import InputError
    from rodsim.storage.graph_file import read_graph
    from rodsim.storage.trajectory_file import read_trajectory

    graph = read_graph(args.graph)
    run = read_trajectory(args.trajectory, graph=graph)
    if run.frame_count < 2:
        raise InputError(f"{args.trajectory}: holds {run.frame_count} frame(s); a comparison "
                         "needs at least two")
    attributes = run.attributes
    duration = float(run.time[-1] - run.time[0])
    wall = float(attributes.get("wall_time_s", math.nan))
    rest, edges = run.node_position[0], graph.edge_nodes
    length = metrics.rod_length(rest, edges)
    chain = metrics.is_chain(edges, graph.node_count)
    result = {
        "trajectory": str(args.trajectory), "reference": str(args.reference),
        "method": attributes.get("method"), "mode_count": attributes.get("mode_count"),
        "dt": attributes.get("dt"), "steps": attributes.get("steps"),
        "node_count": graph.node_count, "length_m": length,
        "complete": run.complete, "status": attributes.get("status"),
        "simulated_s": duration, "wall_time_s": wall,
        "wall_per_simulated_s": wall / duration if duration > 0 else math.nan,
    }
    result.update(metrics.intrinsic_metrics(run.time, run.node_position, edges, length=length))
    reference = args.reference
    if reference in ("elastica", "beam"):
        if not chain:
            raise InputError(f"{args.graph}: --reference {reference} needs a single rod "
                             "with nodes numbered along it")
        scenario = _scenario(args, run)
    if reference == "elastica":
        from rodsim.reference.scene import cantilever_reference

        solution = cantilever_reference(graph, scenario)
        if solution is None:
            raise InputError(f"{scenario.source}: not a planar cantilever scene (straight rod "
                             "clamped at node 0, constant gravity across it and/or a dead "
                             "force on the last node); use --reference beam or REF.h5")
        result["reference_kind"] = "elastica"
        result.update(metrics.static_metrics(run.node_position, solution.centreline,
                                             length=length, reference_fractions=(
                                                 solution.arc_length / solution.length)))
    elif reference == "beam":
        kind, value = _beam_reference(graph, scenario, scenario.source)
        result["reference_kind"] = f"beam_{kind}"
        if kind == "frequency":
            result.update(metrics.frequency_metrics(run.time, run.node_position, value))
        elif kind == "twist":
            if run.node_rotation is None:
                raise InputError(f"{args.trajectory}: stores no rotations; add rotation to "
                                 "output.fields to measure a twist")
            axis, twist = value
            result.update(metrics.twist_metrics(run.node_position, run.node_rotation, axis,
                                                twist, length=length))
        else:
            result.update(metrics.static_metrics(run.node_position, value, length=length))
    else:
        if reference == "full":
            other = _full_reference(args, run, graph)
            result["reference_kind"] = "full"
        else:
            other = read_trajectory(reference)
            result["reference_kind"] = "trajectory"
        result["reference_method"] = other.attributes.get("method")
        same_graph = other.node_position.shape[1] == graph.node_count
        if not (chain or same_graph):
            raise InputError(f"{reference}: the reference has {other.node_position.shape[1]} "
                             f"nodes and the run {graph.node_count}; a graph that is not a "
                             "single rod is compared node by node, so run the reference on "
                             "the same graph")
        if chain:
            result.update(metrics.trajectory_metrics(
                run.time, run.node_position, other.time, other.node_position,
                length=length, chain=chain))
        if same_graph:
            result.update(metrics.node_metrics(
                run.time, run.node_position, other.time, other.node_position,
                rotations=run.node_rotation, reference_rotations=other.node_rotation))
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in result.items()}


def _summary(result: dict) -> str:
    def show(key: str, label: str, unit: str = " L") -> str | None:
        value = result.get(key)
        return None if value is None else f"{label} {value:.3g}{unit}"

    parts = [show("settled_tip_error", "settled tip error"),
             show("tip_rms_error", "tip RMS"),
             show("centreline_rms_error", "centreline RMS"),
             show("frequency_error", "frequency error", ""),
             show("twist_error", "twist error", ""),
             show("node_error_max_displacement", "settled node error / U", ""),
             show("node_error_time_rms_displacement", "node error RMS over time / U", ""),
             show("edge_length_change_max", "edge length change", ""),
             show("wall_per_simulated_s", "wall", " s per simulated s")]
    state = "" if result["complete"] else f" [incomplete: {result['status']}]"
    return (f"{result['trajectory']}: {result['method']} vs {result['reference']}: "
            + ", ".join(p for p in parts if p) + state)


def main(args) -> int:
    import json

    from rodsim.storage.common import atomic_output, check_writable_output

    if args.json:
        check_writable_output(args.json)
    result = compare(args)
    if args.json:
        with atomic_output(args.json) as temporary:
            temporary.write_text(json.dumps(result, indent=1) + "\n")
    print(_summary(result))
    return 0
