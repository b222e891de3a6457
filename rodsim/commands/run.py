"""``rodsim run SCENARIO.yaml --graph GRAPH.h5 --modes MODES.h5 -o TRAJ.h5``."""

from __future__ import annotations

import signal
import sys
import threading

EPILOG = """scenario keys (SI units; see rodsim/config/scenario.py for the full table):
  method      modal_warping | modal_warping_edges | modal_warping_explicit |
              linear_modal | linear_full | modal_chain | nonlinear_full
                                                               (default modal_warping)
  analysis    dynamic (default) | static: the equilibrium by load stepping, with
              static: {increments, time}; nonlinear_full only; the trajectory's
              time holds the load factors 0..1
  time        {dt, duration} or {dt, steps}
  damping     {mass (1/s), stiffness (s)}: C = mass M + stiffness K
  loads       gravity: [gx, gy, gz] or {acceleration, profile};
              point: [{nodes | select, force, torque, frame: world | node, profile}]
  profile     constant | {ramp | smooth_ramp | pulse: {start, duration}} |
              {sine: {frequency, phase}}
  initial     velocity: [{nodes | select, velocity, angular_velocity, center}]
  support     rotation: {axis, rate, center, profile} and/or
              translation: {velocity, profile}, or keyframes: [{time, position, rotation}];
              body: {sphere: {radius, center}} | {box: {size, center}} | {mesh: FILE}
              (drawn by rodsim render with the support's motion; no contact)
  solver      {iterations, tolerance, spectral_radius}
  output      {every, fields: [position, rotation, velocity], energy}
  checks      {energy_factor}
  render      passed to rodsim render

interruption: Ctrl-C (SIGINT) or SIGTERM stops the run after the step in progress and
keeps TRAJ.h5 with the frames done, marked incomplete, with a checkpoint of the state;
'rodsim run ... --resume' continues it and gives the uninterrupted run's result bit for
bit. A second signal stops at once. A killed run (kill -9) leaves TRAJ.h5 untouched and
a hidden .TRAJ.h5.*.partial file that --resume continues from its last checkpoint.
"""


def register(subparsers) -> None:
    import argparse

    parser = subparsers.add_parser(
        "run",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        help="integrate a scenario into a trajectory",
        description="Integrate the scenario's loads over time with the chosen method "
        "(modal_warping, modal_warping_edges, modal_warping_explicit, linear_modal, "
        "linear_full, modal_chain, nonlinear_full), or solve its statics "
        "(analysis: static), and store the "
        "trajectory: world positions, node rotation vectors, optionally velocities, and "
        "energies. A run that diverges stops with exit code 1 and keeps the frames stored "
        "so far in TRAJ.h5, marked incomplete.",
    )
    parser.add_argument("scenario", metavar="SCENARIO.yaml", help="scenario YAML")
    parser.add_argument("--graph", required=True, metavar="GRAPH.h5", help="rod graph")
    parser.add_argument("--modes", metavar="MODES.h5",
                        help="modal basis of that graph (linear_full uses it only to size "
                        "its divergence check; nonlinear_full needs none)")
    parser.add_argument("-o", "--output", required=True, metavar="TRAJ.h5",
                        help="trajectory HDF5 file to write")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted or killed run of the same inputs into "
                        "TRAJ.h5 (nothing to do if it is complete; starts from t = 0 if "
                        "there is nothing to continue)")
    parser.add_argument("--checkpoint-interval", type=_positive_seconds, default=2.0,
                        metavar="SECONDS", help="wall time between checkpoints of the state "
                        "(default 2): at most this much work is lost to a kill -9")
    parser.set_defaults(handler=main)


def _positive_seconds(text: str) -> float:
    import argparse
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


class _StopOnSignal:
    """SIGINT and SIGTERM ask the run to stop after the step in progress (``requested()``
    becomes true); a second signal raises KeyboardInterrupt at once. Handlers are installed
    on entry and the previous ones restored on exit (main thread only; elsewhere this only
    watches nothing)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signal_number: int | None = None
        self._previous: dict = {}

    def requested(self) -> bool:
        return self.signal_number is not None

    def _handle(self, number, frame) -> None:
        if self.signal_number is not None:
            raise KeyboardInterrupt
        self.signal_number = number

    def __enter__(self) -> _StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for number in self.SIGNALS:
                self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous.clear()


def _warn(message: str) -> None:
    print(f"rodsim run: warning: {message}", file=sys.stderr)


def _check_rigid_motions(scenario, graph, basis, loads) -> None:
    """Refuse a modal run of a structure that nothing holds when its modes dropped the
    rigid-body motions (``modes.rigid: drop``) and a load has a net force or moment: the
    modes cannot carry that motion, so the load would silently be lost."""
    import numpy as np

    from rodsim.errors import InputError
    from rodsim.methods.registry import FULL_METHODS

    if (scenario.method in FULL_METHODS or basis.fixed_dof.any()
            or basis.rigid_mode_count):
        return
    for pattern in loads.patterns:
        force = pattern.values[:, :3]
        moment = pattern.values[:, 3:] + np.cross(graph.node_position[pattern.nodes], force)
        net = np.linalg.norm(force.sum(axis=0)) + np.linalg.norm(moment.sum(axis=0))
        if net > 1e-9 * float(np.abs(pattern.values).sum()):
            raise InputError(
                f"{scenario.source}: loads.{pattern.name}: no constraint holds the structure "
                "and its modes keep no rigid-body motion (modes.rigid: drop), so the net "
                "force of this load would be lost; add a constraint or use modes.rigid: keep")


def _fixed_dofs(graph, basis):
    """(N, 6) bool fixed DOFs: the modes file's, or the graph's constraints without one."""
    from rodsim.fem.assembly import fixed_dof_mask

    return fixed_dof_mask(graph) if basis is None else basis.fixed_dof


def build_model(scenario, graph, basis):
    """The ``methods.base.Model`` of a scenario on a graph with its modal basis (None for
    a method that needs none). K and M are assembled (scipy.sparse) for ``linear_full``
    only; the others get M as an operator (``fem.assembly.ElementMass``: the gravity load,
    initial velocities) and no K."""
    from rodsim.methods.base import Model
    from rodsim.scene.loads import build_forcing, build_loads

    if scenario.method == "linear_full":
        from rodsim.fem.assembly import assemble

        stiffness, mass = assemble(graph)
    else:
        from rodsim.fem.assembly import ElementMass

        stiffness, mass = None, ElementMass(graph)
    loads = build_loads(scenario, graph, mass)
    fixed = _fixed_dofs(graph, basis)
    if basis is not None:
        _check_rigid_motions(scenario, graph, basis, loads)
    for pattern in loads.patterns:
        if pattern.name != "gravity" and fixed[pattern.nodes].all():
            _warn(f"{scenario.source}: loads.{pattern.name}: every selected node is fixed, "
                  "so this load does nothing")
    motion = inertial = None
    if scenario.support is not None:
        from rodsim.scene.supports import inertial_patterns, support_motion

        motion = support_motion(scenario.support)
        if not fixed.any():
            _warn(f"{scenario.source}: support: the graph has no constrained nodes to ride "
                  "the support; the rod only sees the frame's inertial forces")
        pivot = getattr(motion, "pivot", None)
        inertial = inertial_patterns(mass, graph.node_position,
                                     pivot if pivot is not None else [0.0, 0.0, 0.0])
    forcing = build_forcing(loads, motion=motion, inertial=inertial)
    from rodsim.scene.handles import build_handles
    from rodsim.scene.initial_pose import initial_pose

    return Model(rest_position=graph.node_position, mass=mass, stiffness=stiffness,
                 basis=basis, forcing=forcing, damping=scenario.damping,
                 dt=scenario.time.dt, solver=scenario.solver, edge_nodes=graph.edge_nodes,
                 graph=graph, loads=loads,
                 initial_pose=initial_pose(scenario, graph, fixed),
                 handles=build_handles(scenario, graph, fixed))


def _read_basis(args, scenario, graph):
    """The modes of ``--modes``, or None for a method that needs none."""
    from rodsim.errors import InputError
    from rodsim.methods.registry import MODELESS_METHODS
    from rodsim.storage.modes_file import read_modes

    if args.modes is None:
        if scenario.method not in MODELESS_METHODS:
            raise InputError(f"{scenario.source}: method {scenario.method} needs the graph's "
                             "modes: give --modes MODES.h5 (made by rodsim modes)")
        return None
    return read_modes(args.modes, graph=graph)


def main(args) -> int:
    from rodsim.config import load_scenario
    from rodsim.errors import SimulationError
    from rodsim.methods.compiling import announce
    from rodsim.methods.registry import FULL_METHODS, make_stepper
    from rodsim.scene.loads import initial_velocity
    from rodsim.simulate import ENERGY_NAMES, simulate
    from rodsim.storage.common import check_writable_output, sha256_file
    from rodsim.storage.graph_file import read_graph
    from rodsim.storage.trajectory_file import (
        TrajectoryWriter,
        find_resume_point,
        remove_stale_partials,
    )

    scenario = load_scenario(args.scenario)
    check_writable_output(args.output)
    graph = read_graph(args.graph)
    basis = _read_basis(args, scenario, graph)
    if scenario.analysis == "static":
        from rodsim.commands.run_static import run_static

        return run_static(args, scenario, graph)
    model = build_model(scenario, graph, basis)
    output = scenario.output
    energies = ENERGY_NAMES if output.energy else ()
    time = scenario.time
    free_dofs = int((~_fixed_dofs(graph, basis)).sum())
    full = scenario.method in FULL_METHODS
    attributes = {
        "method": scenario.method,
        "dof_count": free_dofs,
        "dt": time.dt, "steps": time.steps, "every": output.every,
        "graph_digest": graph.digest(),
        "modes_digest": sha256_file(args.modes) if args.modes else "",
        "scenario_text": scenario.text, "wall_time_s": float("nan"),
        "cpu_time_s": float("nan"),
    }
    resume = None
    if getattr(args, "resume", False):
        resume = find_resume_point(args.output, attributes=attributes)
        if resume is not None and resume.complete:
            print(f"{args.output}: already complete (same scenario, graph and modes); "
                  "nothing to resume")
            return 0
        if resume is None:
            _warn(f"{args.output}: nothing to resume; running from t = 0")
        else:
            done = resume.checkpoint.step
            print(f"rodsim run: resuming {resume.source.name} at step {done} of {time.steps} "
                  f"(t = {resume.checkpoint.state.time:.6g} s, {resume.frame_count} frames)")
    else:
        remove_stale_partials(args.output)
    announce(scenario.method)  # names the method in the compile line, if numba compiles
    # A resumed run steps with the kernels it started with (their results differ by more
    # than rounding between numpy and numba for modal_warping).
    stepper = make_stepper(scenario.method, model, steps=time.steps,
                           kernels=resume.kernels if resume is not None else None)
    state = stepper.initial_state(initial_velocity(scenario, graph))
    attributes["mode_count"] = (0 if full
                                else getattr(stepper, "mode_count", basis.mode_count))
    attributes["kernels"] = getattr(stepper, "kernels", "numpy")
    from rodsim.scene.supports import stored_support

    support, pose = stored_support(scenario.support, model.forcing.motion)
    with _StopOnSignal() as stop, TrajectoryWriter(
            args.output, node_count=graph.node_count, fields=output.fields,
            energies=energies, attributes=attributes, resume=resume,
            support=support) as writer:
        def sink(frame) -> None:
            writer.append(frame.time, energy=frame.energy, support=pose(frame.time),
                          **frame.arrays)

        try:
            result = simulate(stepper, state, steps=time.steps, every=output.every,
                              fields=output.fields, energy=output.energy, sink=sink,
                              energy_factor=scenario.checks.energy_factor,
                              progress_description=f"run {scenario.method}",
                              resume_from=resume.checkpoint if resume else None,
                              on_checkpoint=writer.checkpoint,
                              checkpoint_interval_s=getattr(args, "checkpoint_interval", 2.0),
                              stop_requested=stop.requested)
        except SimulationError as error:
            writer.keep_partial(f"diverged: {error}")
            raise SimulationError(f"{error}; the {writer.frame_count} frames stored so far "
                                  f"are in {args.output} (marked incomplete)") from None
        except KeyboardInterrupt:  # a second signal: the last periodic checkpoint stays
            writer.keep_partial("interrupted")
            raise
        writer.set_attributes(wall_time_s=result.wall_time_s, cpu_time_s=result.cpu_time_s,
                              steps_done=result.steps,
                              unconverged_steps=result.unconverged_steps,
                              iterations_per_step=result.iterations_per_step)
        if hasattr(stepper, "reset_statistics"):  # Newton statistics of this process's steps
            done = result.steps - (resume.checkpoint.step if resume else 0)
            writer.set_attributes(matrices_per_step=stepper.matrix_count / max(done, 1),
                                  split_steps=int(stepper.split_steps))
        if result.interrupted:
            name = signal.Signals(stop.signal_number).name
            writer.keep_partial(f"interrupted by {name} at step {result.steps} of "
                                f"{time.steps}; continue with rodsim run --resume")
            writer.close(complete=False, status=str(writer.h5.attrs["status"]))
    remove_stale_partials(args.output)  # killed runs' files: this result supersedes them
    if result.interrupted:
        print(f"rodsim run: interrupted ({name}) at step {result.steps} of {time.steps}; the "
              f"{writer.frame_count} frames done and a checkpoint are in {args.output} "
              "(marked incomplete); continue with the same command and --resume",
              file=sys.stderr)
        return 128 + stop.signal_number
    rate = result.steps / result.wall_time_s if result.wall_time_s > 0 else float("inf")
    size = ("all free DOFs" if full
            else f"{getattr(stepper, 'mode_count', basis.mode_count)} modes")
    resumed = f" (resumed at step {resume.checkpoint.step})" if resume else ""
    print(f"{args.output}: {result.steps} steps of {scenario.method} ({size}) in "
          f"{result.wall_time_s:.3g} s ({rate:.3g} steps/s), {writer.frame_count} "
          f"frames{resumed}")
    if result.unconverged_steps:
        _warn(f"the force rotation missed its tolerance on {result.unconverged_steps} steps; "
              "raise solver.iterations or lower dt")
    return 0
