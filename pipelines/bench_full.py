"""nonlinear_full against its speed targets (issue 16), through the CLI as a user runs it.

Three cases, each a fresh ``rodsim run`` process (imports count, as does any compile):

- lattice: the paper's lattice (``pipelines/make_tree.py``, configs/structures/paper_tree.yaml
  at rubber density 1100 kg/m^3 instead of the file's 100 times that, which collapses beyond
  small strain within 0.3 s) under gravity 9.8 m/s^2 along -y, mass damping 2/s, dt = 1/30 s,
  10 s (configs/scenarios/paper_tree/gravity_9.8.yaml with method nonlinear_full): the
  stepping loop's wall time (the trajectory's ``wall_time_s``) against 10 s, faster than
  real time;
- cgal_dino (3,916 nodes, 11,742 rods) and blub_fish (10,786 nodes, 32,352 rods), their
  configs/structures files (20 lowest vertices clamped), static under 9.8 m/s^2 along
  their meshes' down axes (-z, -y; ``analysis: static``, 10 first increments): the solve's wall
  time (``wall_time_s``: the whole load path up to where it stops) against 60 s and 300 s.

Each row has the wall and CPU time, the Newton statistics (updates and matrices per step,
or in all for statics, split steps) and, for statics, where the path stopped and why; the
machine's load average before and after (the machine may be shared: compare runs of one
session). Writes bench_full.json and bench_full.csv under ``--out``.

Usage: python pipelines/bench_full.py [--out outputs/bench/full] [--cases lattice,cgal_dino]
       [--repeats N] [--static-repeats M]   (runs of the lattice, default 3, and of each
       static case, default 1; the median wall time is judged)
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RODSIM = [sys.executable, "-m", "rodsim"]
RUBBER = 1100.0  # kg/m^3
TARGETS_S = {"lattice": 10.0, "cgal_dino": 60.0, "blub_fish": 300.0}
# mesh -> (file, the gravity vector: -z for the dino, -y for the fish, their meshes' up axes,
# as pipelines/full_statics.py)
MESHES = {"cgal_dino": ("configs/meshes/cgal_dino.off", "[0.0, 0.0, -9.8]"),
          "blub_fish": ("configs/meshes/blub_fish.obj", "[0.0, -9.8, 0.0]")}
STATIC = ("loads:\n  gravity: {gravity}\nmethod: nonlinear_full\nanalysis: static\n"
          "static: {{increments: 10}}\noutput: {{every: 1}}\n")


def _cli(arguments: list[str]) -> str:
    done = subprocess.run([*RODSIM, *arguments], cwd=ROOT, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"bench_full: rodsim {arguments[0]} failed ({done.returncode}):\n"
                         f"{done.stdout}{done.stderr}")
    return done.stdout + done.stderr


def prepare(folder: Path) -> dict[str, tuple[Path, Path]]:
    """(graph, scenario) of every case, written under ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    mesh = folder / "paper_tree.obj"
    subprocess.run([sys.executable, str(ROOT / "pipelines/make_tree.py"), "-o", str(mesh)],
                   check=True, capture_output=True)
    text = (ROOT / "configs/structures/paper_tree.yaml").read_text()
    if "density: 110000.0" not in text:
        raise SystemExit("bench_full: paper_tree.yaml's density is not the expected 110000")
    structure = folder / "paper_tree_rubber.yaml"
    structure.write_text(text.replace("density: 110000.0", f"density: {RUBBER}"))
    scenario = (ROOT / "configs/scenarios/paper_tree/gravity_9.8.yaml").read_text()
    lattice = folder / "lattice.yaml"
    lattice.write_text(scenario.replace("method: modal_warping", "method: nonlinear_full"))
    cases = {"lattice": (folder / "paper_tree.h5", lattice)}
    _cli(["build", str(mesh), "--config", str(structure), "-o", str(cases["lattice"][0])])
    for name, (path, gravity) in MESHES.items():
        graph, static = folder / f"{name}.h5", folder / f"{name}_static.yaml"
        static.write_text(STATIC.format(gravity=gravity))
        _cli(["build", path, "--config", f"configs/structures/{name}.yaml", "-o", str(graph)])
        cases[name] = (graph, static)
    return cases


def run_case(name: str, graph: Path, scenario: Path, folder: Path) -> dict:
    """One ``rodsim run``; its times and Newton statistics from the trajectory's attributes."""
    import h5py

    output = folder / f"{name}_run.h5"
    before = os.getloadavg()[0]
    started = time.perf_counter()
    text = _cli(["run", str(scenario), "--graph", str(graph), "-o", str(output)])
    process = time.perf_counter() - started
    row = {"case": name, "process_s": round(process, 2), "load_before": round(before, 2),
           "load_after": round(os.getloadavg()[0], 2), "target_s": TARGETS_S[name]}
    with h5py.File(output, "r") as h5:
        attrs = h5.attrs
        row["wall_s"] = round(float(attrs["wall_time_s"]), 2)
        row["cpu_s"] = round(float(attrs["cpu_time_s"]), 2)
        if attrs.get("analysis", "dynamic") == "static":
            row["updates"] = int(attrs["static_iterations"])
            row["matrices"] = int(attrs.get("static_matrices", -1))
            row["load_steps"] = int(attrs["steps"])
            row["limit_load_factor"] = float(attrs["limit_load_factor"])
            row["message"] = str(attrs["static_message"])
        else:
            steps = int(attrs["steps_done"])
            row["updates_per_step"] = round(float(attrs["iterations_per_step"]), 3)
            row["matrices_per_step"] = round(float(attrs.get("matrices_per_step", -1)), 3)
            row["split_steps"] = int(attrs.get("split_steps", -1))
            row["steps"] = steps
    row["output"] = text.strip().splitlines()[-1] if text.strip() else ""
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "outputs/bench/full")
    parser.add_argument("--cases", default=",".join(TARGETS_S))
    parser.add_argument("--repeats", type=int, default=3, help="runs of the lattice")
    parser.add_argument("--static-repeats", type=int, default=1,
                        help="runs of each static case (minutes each)")
    args = parser.parse_args()
    names = [name for name in args.cases.split(",") if name]
    unknown = set(names) - set(TARGETS_S)
    if unknown:
        raise SystemExit(f"bench_full: unknown cases {sorted(unknown)}; known {list(TARGETS_S)}")
    cases = prepare(args.out)
    rows, summary = [], []
    for name in names:
        repeats = args.repeats if name == "lattice" else args.static_repeats
        runs = [run_case(name, *cases[name], args.out) for _ in range(repeats)]
        rows += runs
        wall = statistics.median(run["wall_s"] for run in runs)
        verdict = "PASS" if wall < TARGETS_S[name] else "FAIL"
        last = runs[-1]
        newton = (f"{last['updates_per_step']} updates, {last['matrices_per_step']} matrices a "
                  f"step, {last['split_steps']} split steps" if "steps" in last else
                  f"{last['load_steps']} load steps, {last['updates']} updates, "
                  f"{last['matrices']} matrices; {last['message']}")
        line = (f"{name}: {wall:.1f} s wall (median of {len(runs)}: "
                f"{', '.join(str(run['wall_s']) for run in runs)}; CPU "
                f"{', '.join(str(run['cpu_s']) for run in runs)} s) against "
                f"{TARGETS_S[name]:.0f} s: {verdict}; {newton}; load "
                f"{last['load_before']} -> {last['load_after']}")
        print(line, flush=True)
        summary.append({"case": name, "median_wall_s": wall, "verdict": verdict})
    (args.out / "bench_full.json").write_text(json.dumps({"runs": rows, "summary": summary},
                                                         indent=1))
    keys = sorted({key for row in rows for key in row})
    with open(args.out / "bench_full.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()
