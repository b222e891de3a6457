"""Cost of a modal warping step and of the precompute, against size (``make bench``).

Step parts (the compiled kernels of ``rodsim.methods.warping.blocks``, one core, BLAS limited to one
thread), on random modes scaled so that node rotations reach 1 rad:

- ``force``: one force evaluation, Phi^T R(q)^T F (force projection);
- ``jacobian``: the extra cost of its Jacobian (once per step);
- ``reconstruction``: warped positions of every node in a pass of their own, and
  ``fused``: their extra cost inside a force evaluation (what a gravity step pays);
- ``update``: the modal update (propagation, Newton's m x m solve) of a step with no nodes;
- ``step``: a whole fused modal_warping step (two evaluations, one Jacobian, positions of
  every node), its guess 1e-4 off the step's solution so that Newton converges in its
  second evaluation, as in the real runs (``evaluations`` says how many it took);
- ``floor``: the two matrix-vector products with the mode matrix a step cannot avoid,
  Phi^T f and Phi q (numpy/BLAS, float64 and float32), measured in the same run;
  ``ratio`` = step / floor (float64).

Against node count (32 .. 50,000 nodes = 300,000 DOFs, 8 modes) and mode count (2 .. 128,
10,786 nodes as blub_fish). Then blub_fish's own step (``fish_step``: real modes and
states of a gravity run, against the floor of its mode matrix; the target is 3 floors) and
the real runs through ``simulate`` (every node reconstructed and handed over every step):
the paper rod, the paper helix and blub_fish under gravity on a fixed base, and the
helix on its swinging sphere (fig. 3) and blub_fish on its rocking base (fig. 6),
steps/s wall and per CPU second. Then
the precompute (``compute_modes``: assembly, factorization, eigen-solve) of triangulated
grid meshes of rods against size, each in a fresh process for its peak memory (RSS).

Times are the best of many short repeats of thread CPU time: the machine is shared, and
the best repeat is the one least disturbed; wall-clock rates of the real runs are the best
of three.

The summary ends with the targets: blub_fish's step / floor <= 3 and >= 1,000 steps per
CPU second in the real run; on a moving support (issue 19) the rocking fish >= 1,000 and
the swinging helix >= 10,000 steps per CPU second, each within 1.3x of its fixed base.

Usage: python pipelines/bench_step.py [--out outputs/bench] [--quick | --fish]
Writes step_nodes.csv, step_modes.csv, runs.csv, fish_step.csv, precompute.csv and PNG
plots (--fish: runs.csv and fish_step.csv only).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
NODE_COUNTS = (32, 128, 512, 2048, 10786, 32768, 50000)
MODE_COUNTS = (2, 4, 8, 16, 32, 64, 128)
GRID_SIDES = (16, 32, 64, 100, 128)  # grid meshes of side^2 nodes for the precompute


def best_time(function, *, budget_s: float = 0.4, repeats: int = 25) -> float:
    """Best per-call thread CPU time (s) of ``function`` over short repeats."""
    function()
    start = time.thread_time()
    function()
    single = max(time.thread_time() - start, 1e-7)
    calls = max(1, min(50, int(budget_s / repeats / single)))
    best = float("inf")
    for _ in range(repeats):
        start = time.thread_time()
        for _ in range(calls):
            function()
        best = min(best, (time.thread_time() - start) / calls)
    return best


def _random_modes(node_count: int, mode_count: int, seed: int = 0):
    """Random (n, 6, m) modes, rest positions, a load, and q with 1 rad."""
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(node_count, 6, mode_count))
    q = rng.normal(size=mode_count)
    q *= 1.0 / np.linalg.norm(phi[:, 3:] @ q, axis=1).max()
    # Loads scaled with 1 / (n m) so that Newton's matrix I - J b0 stays near I at every
    # size, as a real structure's: with unit loads on every node the synthetic step's Newton
    # did not converge at 50,000 nodes or 32 modes (timings of a pass do not depend on it).
    values = rng.normal(size=(1, node_count, 6)) * (1000.0 / (node_count * mode_count))
    rest = rng.normal(size=(node_count, 3))
    return phi, rest, values, q


def step_parts(node_count: int, mode_count: int) -> dict:
    """Times (s) of the parts of a step of ``node_count`` nodes and ``mode_count`` modes."""
    from rodsim.methods.integrators import modal_propagator
    from rodsim.methods.warping import blocks as wb
    from rodsim.methods.warping import layout

    phi, rest, values, q = _random_modes(node_count, mode_count)
    modes = layout.block_modes(phi, rest, np.arange(node_count))
    loads = layout.block_loads(modes, values)
    one = np.ones(1)
    row = {"nodes": node_count, "modes": mode_count}
    force = best_time(lambda: wb.blocked_pass(modes, q, loads=loads, coefficients=one))
    row["force"] = force
    row["jacobian"] = best_time(lambda: wb.blocked_pass(
        modes, q, loads=loads, coefficients=one, with_jacobian=True)) - force
    row["reconstruction"] = best_time(lambda: wb.blocked_pass(modes, q, positions=True))
    row["fused"] = best_time(lambda: wb.blocked_pass(
        modes, q, loads=loads, coefficients=one, positions=True)) - force
    eigenvalue = np.linspace(10.0, 1000.0, mode_count)
    propagator = modal_propagator(eigenvalue, np.full(mode_count, 2.0), 1.0 / 30.0)
    empty = layout.block_modes(phi[:0], rest[:0], np.arange(0))
    zero = np.zeros(mode_count)
    row["update"] = best_time(lambda: wb.blocked_step(
        propagator, q, zero, modes=empty, loads=layout.block_loads(empty, values[:, :0]),
        coefficients=one, fixed=zero, guess=zero, implicit=True, tolerance=-1.0,
        iterations=2, positions=None))
    # A step as the stepper runs it: the guess near the step's own solution (1e-4 off;
    # blub_fish's extrapolated guesses are ~1e-2 off, closer to a less turned solution),
    # so that Newton converges in its second evaluation, as in the real runs (2.02).
    positions = np.empty((node_count, 3))

    def step(guess, iterations):
        return wb.blocked_step(propagator, q, zero, modes=modes, loads=loads,
                               coefficients=one, fixed=zero, guess=guess, implicit=True,
                               tolerance=1e-8, iterations=iterations, positions=positions)

    solution = step(wb.blocked_pass(modes, q, loads=loads, coefficients=one)["force"], 50)
    guess = solution.force * (1.0 + 1e-4)
    row["step"] = best_time(lambda: step(guess, 4))
    row["evaluations"] = step(guess, 4).evaluations
    matrix = np.ascontiguousarray(np.moveaxis(phi, -1, 0).reshape(mode_count, -1).T)
    f = np.ones(matrix.shape[0])
    matrix32, f32, q32 = matrix.astype(np.float32), f.astype(np.float32), q.astype(np.float32)
    row["floor"] = best_time(lambda: (matrix.T @ f, matrix @ q))
    row["floor32"] = best_time(lambda: (matrix32.T @ f32, matrix32 @ q32))
    row["ratio"] = row["step"] / row["floor"]
    return row


def _cpu_rate(graph, basis, scenario, short_scenario, steps: int, short: int) -> float:
    """Steps per CPU second of the stepping loop: the CPU time of a run less that of a
    shorter one (set-up cancels), so that waiting for a shared core does not count."""
    from bench_run import _run

    cpu = []
    for case in (scenario, short_scenario):
        start = time.thread_time()
        _run(graph, basis, case, keep=lambda i: False)
        cpu.append(time.thread_time() - start)
    return (steps - short) / max(cpu[0] - cpu[1], 1e-9)


def fish_step(graph, basis, folder: Path) -> dict:
    """The real blub_fish step (must-show): modal_warping under gravity at dt = 1/30 s
    with every node's position reconstructed (the step's last force evaluation makes them;
    ``positions`` reads them), timed over 50 consecutive states of a run from rest (steps
    10 .. 59), against the floor of the fish's own mode matrix, Phi^T f and Phi q, in the
    same run."""
    from bench_run import _scenario, _scene

    from rodsim.commands.run import build_model
    from rodsim.methods.registry import make_stepper
    from rodsim.scene.loads import initial_velocity

    scenario = _scenario(_scene("modal_warping", "{gravity: [0, -9.8, 0]}", duration=2.0),
                         folder)
    stepper = make_stepper(scenario.method, build_model(scenario, graph, basis))
    state = stepper.initial_state(initial_velocity(scenario, graph))
    states = []
    for index in range(60):
        state = stepper.step(state)
        if index >= 10:
            states.append(state)

    def run() -> None:
        for current in states:
            stepper.positions(stepper.step(current))

    stepper.iteration_count = stepper.jacobian_count = 0
    run()
    evaluations = stepper.iteration_count / len(states)
    jacobians = stepper.jacobian_count / len(states)
    # Many repeats of each, alternating: on a shared machine the best of a few varied by
    # 50% from run to run.
    matrix = np.ascontiguousarray(np.asarray(basis.matrix, dtype=np.float64))
    f, q = np.ones(matrix.shape[0]), np.ones(matrix.shape[1])
    step = floor = float("inf")
    for _ in range(4):
        step = min(step, best_time(run, repeats=10, budget_s=0.2) / len(states))
        floor = min(floor, best_time(lambda: (matrix.T @ f, matrix @ q), repeats=10,
                                     budget_s=0.2))
    return {"nodes": graph.node_count, "modes": basis.mode_count, "step": step,
            "floor": floor, "ratio": step / floor, "evaluations_per_step": evaluations,
            "jacobians_per_step": jacobians}


def real_runs(folder: Path, *, quick: bool) -> tuple[list[dict], dict]:
    """Steps/s of modal_warping through ``simulate`` in the scenes of ``RUNS``: wall clock
    (best of 3) and per CPU second (best of 3); and ``fish_step``."""
    sys.path.insert(0, str(ROOT / "pipelines"))
    from bench_run import _rate, _scenario, _scene, _structure

    rows = []
    (folder / "short").mkdir(parents=True, exist_ok=True)
    structures = {}
    for name, structure, mesh, steps, scene in RUNS:
        if structure not in structures:
            structures[structure] = _structure(structure, mesh)
        graph, basis, modes_s = structures[structure]
        if name == "blub_fish":
            fish = fish_step(graph, basis, folder)
        steps = steps // 10 if quick else steps
        short = steps // 10
        text = scene if scene.startswith("{") else (ROOT / scene).read_text()

        def scenario_of(count: int, where: Path, text=text):
            if text.startswith("{"):  # world loads on a fixed base
                return _scenario(_scene("modal_warping", text, duration=count / 30), where)
            return _scenario(re.sub(r"duration: [0-9.]+", f"duration: {count / 30!r}",
                                    text), where)

        rate, evaluations = _rate(graph, basis, scenario_of(steps, folder), 1 if quick else 3)
        cpu_rate = 0.0
        for _ in range(1 if quick else 3):
            cpu_rate = max(cpu_rate, _cpu_rate(graph, basis, scenario_of(steps, folder),
                                               scenario_of(short, folder / "short"), steps,
                                               short))
        rows.append({"structure": name, "nodes": graph.node_count, "modes": basis.mode_count,
                     "steps": steps, "steps_per_second": rate,
                     "steps_per_cpu_second": cpu_rate,
                     "evaluations_per_step": evaluations, "modes_seconds": modes_s})
    return rows, fish


# The real runs: (row, structure, mesh, steps, world loads on a fixed base or a scenario
# file with a moving support, run at its own loads for ``steps`` steps).
RUNS = (("paper_rod", "paper_rod", None, 30000, "{gravity: [0, -9.8, 0]}"),
        ("paper_helix", "paper_helix", None, 30000, "{gravity: [0, 0, 9.8]}"),
        ("helix_swinging", "paper_helix", None, 30000,
         "configs/scenarios/paper_helix/swinging_sphere.yaml"),
        ("blub_fish", "blub_fish", "blub_fish.obj", 600, "{gravity: [0, -9.8, 0]}"),
        ("fish_rocking", "blub_fish", "blub_fish.obj", 600,
         "configs/scenarios/blub_fish/rocking.yaml"))


def _grid_obj(side: int, path: Path) -> None:
    """A side x side triangulated grid, 1.4 m across, as an OBJ."""
    axis = np.linspace(0.0, 1.4, side)
    x, z = np.meshgrid(axis, axis, indexing="ij")
    lines = [f"v {a:.9g} 0 {b:.9g}" for a, b in zip(x.ravel(), z.ravel(), strict=True)]
    index = np.arange(side * side).reshape(side, side) + 1
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
    c, d = index[:-1, 1:].ravel(), index[1:, 1:].ravel()
    lines += [f"f {p} {q} {r}" for p, q, r in zip(a, b, d, strict=True)]
    lines += [f"f {p} {q} {r}" for p, q, r in zip(a, d, c, strict=True)]
    path.write_text("\n".join(lines) + "\n")


PRECOMPUTE_CHILD = """
import json, sys, time
from pathlib import Path
from rodsim.geometry.build import build_graph
from rodsim.config import load_structure
from rodsim.modal.modes import compute_modes
config = load_structure(Path(sys.argv[1]))
graph, _ = build_graph(config, Path(sys.argv[2]))
start = time.perf_counter()
basis, report = compute_modes(graph, config.modes)
total = time.perf_counter() - start
# VmHWM: ru_maxrss would keep the parent's peak across exec
peak = next(int(line.split()[1]) for line in open("/proc/self/status")
            if line.startswith("VmHWM")) / 1024
print(json.dumps({"nodes": graph.node_count, "rods": graph.edge_count,
                  "dofs": 6 * graph.node_count, "modes": basis.mode_count,
                  "assembly": report.assembly_s, "factorization": report.factorization_s,
                  "solve": report.solve_s, "total": total, "backend": report.backend,
                  "peak_rss_mb": peak}))
"""


def precompute(folder: Path, sides) -> list[dict]:
    rows = []
    for side in sides:
        mesh = folder / f"grid_{side}.obj"
        _grid_obj(side, mesh)
        structure = folder / f"grid_{side}.yaml"
        structure.write_text(
            "geometry:\n  mesh: {scale: 1.0}\nsection: {shape: circle, diameter: 0.008}\n"
            "material: {density: 1100.0, youngs_modulus: 11.0e6, poisson_ratio: 0.5}\n"
            "constraints:\n  - {select: {box: {min: [-1, -1, -1], max: [1.0e-6, 1, 2]}}, "
            "fix: all}\nmodes: {count: 8}\n")
        done = subprocess.run([sys.executable, "-c", PRECOMPUTE_CHILD, str(structure),
                               str(mesh)], capture_output=True, text=True, check=True)
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _plot(path: Path, rows: list[dict], x: str, columns: tuple[str, ...], *, title: str,
          unit: float = 1e6, ylabel: str = "time per step (us)") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6.4, 4.2))
    xs = [row[x] for row in rows]
    for column in columns:
        style = {"floor": "k--", "floor32": "k:"}.get(column, "-o")
        axes.loglog(xs, [max(row[column], 1e-9) * unit for row in rows], style, label=column,
                    markersize=3)
    axes.set_xlabel(x)
    axes.set_ylabel(ylabel)
    axes.set_title(title)
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


STEP_COLUMNS = ("step", "force", "jacobian", "reconstruction", "fused", "update", "floor",
                "floor32")


def _print_table(title: str, rows: list[dict], key: str) -> None:
    print(title)
    print(f"  {key:>7s} " + " ".join(f"{c:>14s}" for c in STEP_COLUMNS) + "   ratio")
    for row in rows:
        cells = " ".join(f"{row[c] * 1e6:11.1f} us" for c in STEP_COLUMNS)
        print(f"  {row[key]:7d} {cells}   {row['ratio']:5.2f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "bench")
    parser.add_argument("--quick", action="store_true", help="fewer sizes and steps")
    parser.add_argument("--fish", action="store_true", help="only what blub_fish's targets "
                        "need: the parts at 10,786 nodes, the real step and runs")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    from threadpoolctl import threadpool_limits

    from rodsim.methods.warping.kernels import HAVE_NUMBA

    if not HAVE_NUMBA:
        print("bench_step: numba is not installed; the blocked kernels need it")
        return 1
    nodes = NODE_COUNTS[::2] if args.quick else NODE_COUNTS
    modes = MODE_COUNTS[:4] if args.quick else MODE_COUNTS
    if args.fish:
        nodes, modes = (10786,), ()
    with threadpool_limits(limits=1):
        by_nodes = [step_parts(n, 8) for n in nodes]
        _print_table("step parts against node count (8 modes; thread CPU time)", by_nodes,
                     "nodes")
        by_modes = [step_parts(10786, m) for m in modes]
        if by_modes:
            _print_table("step parts against mode count (10,786 nodes)", by_modes, "modes")
        runs, fish_parts = real_runs(args.out, quick=args.quick)
    print("modal_warping through simulate, every node's position every step (best of 3)")
    for row in runs:
        print(f"  {row['structure']:10s} {row['nodes']:6d} nodes {row['modes']:3d} modes "
              f"{row['steps_per_second']:9.0f} steps/s wall, {row['steps_per_cpu_second']:9.0f}"
              f" per CPU s ({row['evaluations_per_step']:.2f} force evaluations/step)")
    sides = () if args.fish else GRID_SIDES[:3] if args.quick else GRID_SIDES
    pre = precompute(args.out, sides)
    if pre:
        print("precompute (compute_modes, 8 modes, grid meshes of rods; wall s, peak RSS)")
    for row in pre:
        print(f"  {row['nodes']:6d} nodes {row['dofs']:7d} DOFs  assembly {row['assembly']:6.2f}"
              f"  factorization {row['factorization']:6.2f}  solve {row['solve']:6.2f}  total "
              f"{row['total']:6.2f} s  {row['peak_rss_mb']:7.0f} MB ({row['backend']})")
    _write_csv(args.out / "runs.csv", runs)
    if not args.fish:
        _write_csv(args.out / "step_nodes.csv", by_nodes)
        _write_csv(args.out / "step_modes.csv", by_modes)
        _write_csv(args.out / "precompute.csv", pre)
        _plot(args.out / "step_nodes.png", by_nodes, "nodes", STEP_COLUMNS,
              title="modal_warping step parts, 8 modes")
        _plot(args.out / "step_modes.png", by_modes, "modes", STEP_COLUMNS,
              title="modal_warping step parts, 10,786 nodes")
        _plot(args.out / "precompute.png", pre, "dofs",
              ("assembly", "factorization", "solve", "total"), title="precompute, 8 modes",
              unit=1.0, ylabel="time (s)")
    fish = next(row for row in runs if row["structure"] == "blub_fish")
    synthetic = next((row for row in by_nodes if row["nodes"] == 10786), None)
    if synthetic is not None:
        print(f"random modes, 10,786 nodes, 8 modes: step {synthetic['step'] * 1e6:.0f} us "
              f"({synthetic['evaluations']} evaluations), floor {synthetic['floor'] * 1e6:.0f}"
              f" us, ratio {synthetic['ratio']:.2f}")
    ratio = fish_parts["ratio"]
    print(f"blub_fish {fish_parts['modes']} modes: step {fish_parts['step'] * 1e6:.0f} us, "
          f"floor {fish_parts['floor'] * 1e6:.0f} us, ratio {ratio:.2f} (target <= 3): "
          f"{'PASS' if ratio <= 3 else 'FAIL'} ({fish_parts['evaluations_per_step']:.2f} force "
          f"evaluations, {fish_parts['jacobians_per_step']:.2f} Jacobians per step)")
    rate = fish["steps_per_cpu_second"]  # one core's rate: a shared machine's wall clock
    print(f"real run: {fish['steps_per_second']:.0f} steps/s wall, "  # also counts waits
          f"{rate:.0f} steps per CPU-s (target 1000): {'PASS' if rate >= 1000 else 'FAIL'}")
    rows = {row["structure"]: row for row in runs}
    for moving, fixed, target in (("fish_rocking", "blub_fish", 1000),
                                  ("helix_swinging", "paper_helix", 10000)):
        rate = rows[moving]["steps_per_cpu_second"]
        ratio = rows[fixed]["steps_per_cpu_second"] / rate
        print(f"{moving}: {rate:.0f} steps per CPU-s (target {target}), {ratio:.2f}x the "
              f"fixed base's time a step (target 1.3x): "
              f"{'PASS' if rate >= target and ratio <= 1.3 else 'FAIL'}")
    _write_csv(args.out / "fish_step.csv", [fish_parts])
    print(f"wrote {args.out}/step_nodes.csv, step_modes.csv, runs.csv, fish_step.csv, "
          "precompute.csv and PNGs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
