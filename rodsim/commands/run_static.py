"""``rodsim run`` of a scenario with ``analysis: static``: the equilibrium path, stored as a
trajectory.

The loads are raised from 0 to their full value (``rodsim.methods.nonlinear_full.static``);
each converged load step is one frame, its ``time`` the load factor (0 for the rest frame,
1 at full load), so ``rodsim render``, ``export`` and ``compare`` read it as any run. Where
the path ends before full load (a limit point, a buckling, an element turned beyond what
small strains allow), that is the result, not an error: the file records
``limit_load_factor`` and ``static_message``, and the command says so and exits 0.
"""

from __future__ import annotations

import sys


def run_static(args, scenario, graph) -> int:
    """Solve, write ``args.output``, print one line; returns the exit code."""
    import time as clock

    import numpy as np

    from rodsim.fem.assembly import assemble, fixed_dof_mask
    from rodsim.methods.nonlinear_full.static import solve_static
    from rodsim.progress import progress
    from rodsim.scene.loads import build_loads
    from rodsim.storage.common import sha256_file
    from rodsim.storage.trajectory_file import TrajectoryWriter, remove_stale_partials

    _, mass = assemble(graph)
    loads = build_loads(scenario, graph, mass)
    motion = None
    if scenario.support is not None:
        from rodsim.scene.supports import support_motion

        motion = support_motion(scenario.support)
    settings = scenario.static
    bar = progress(100, f"static {scenario.method}", unit="%")
    done = [0]

    def advance(factor: float) -> None:
        reached = int(100 * factor)
        bar.update(reached - done[0])
        done[0] = reached

    started, started_cpu = clock.perf_counter(), clock.thread_time()
    try:
        path = solve_static(graph, loads=loads, fixed_dof=fixed_dof_mask(graph),
                            time=settings.time, motion=motion,
                            increments=settings.increments, progress=advance)
    finally:
        bar.close()
    wall, cpu = clock.perf_counter() - started, clock.thread_time() - started_cpu
    fields = scenario.output.fields
    attributes = {
        "method": scenario.method, "analysis": "static", "mode_count": 0,
        "dof_count": int((~fixed_dof_mask(graph)).sum()), "dt": float("nan"),
        "steps": len(path.steps), "every": 1, "graph_digest": graph.digest(),
        "modes_digest": sha256_file(args.modes) if args.modes else "",
        "scenario_text": scenario.text, "wall_time_s": wall, "cpu_time_s": cpu,
        "static_complete": path.complete, "static_iterations": path.iterations,
        "static_matrices": path.matrices,
        "static_message": path.message,
        "limit_load_factor": (float("nan") if path.limit_load_factor is None
                              else float(path.limit_load_factor)),
    }
    remove_stale_partials(args.output)
    rest = graph.node_position
    frames = [(0.0, np.zeros((graph.node_count, 6)))]
    frames += [(factor, state.q.reshape(-1, 6)) for factor, state in path.steps]
    from rodsim.scene.supports import stored_support

    support, pose = stored_support(scenario.support, motion)
    # the support stands at its pose at static.time (at rest without one) in every frame
    static_pose = pose(settings.time if settings.time is not None else 0.0)
    if motion is not None and settings.time is None:
        static_pose = (np.zeros(3), np.zeros(3))
    with TrajectoryWriter(args.output, node_count=graph.node_count, fields=fields,
                          energies=(), attributes=attributes, support=support) as writer:
        for factor, q in frames:
            arrays = {"position": rest + q[:, :3]}
            if "rotation" in fields:
                arrays["rotation"] = q[:, 3:].copy()
            if "velocity" in fields:
                arrays["velocity"] = np.zeros((graph.node_count, 3))
            writer.append(factor, support=static_pose, **arrays)
    reached = path.steps[-1][0] if path.steps else 0.0
    print(f"{args.output}: static {scenario.method}: {len(path.steps)} load steps to load "
          f"factor {reached:.6g} of 1 in {wall:.3g} s ({path.iterations} Newton updates, "
          f"{path.matrices} matrices)")
    if not path.complete:
        print(f"rodsim run: {path.message}", file=sys.stderr)
    return 0
