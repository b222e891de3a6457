"""Scale benchmark (issue 8, ``make bench``): large structures end to end through the CLI.

- koala_50k.obj (49,999 nodes, 149,991 rods; configs/structures/koala.yaml, 16 modes):
  ``rodsim build``, ``rodsim modes`` (recomputed, no cache), ``rodsim run`` of
  configs/scenarios/koala/gravity.yaml (10 s at dt = 1/30, every node every step) and
  ``rodsim render``, each stage's wall time and the total against the 3-minute budget;
- the TressFX mohawk (2,228 strands, 71,296 nodes; configs/structures/mohawk.yaml, 8 modes
  per strand): build, per-strand modes, the 10 s gravity run (three times: the median);
  steps/s of the stepping loop (the trajectory's ``wall_time_s``) against 100 steps/s.

Every stage is a fresh process, as ``make`` runs them, so imports and numba's cache loads
count. Outputs go to a scratch folder (``--out``), not to outputs/runs.

Usage: python pipelines/bench_scale.py [--out outputs/bench/scale] [--skip-render] [--mohawk]
(--mohawk: the mohawk only.) The summary ends with the mohawk's steps/s, PASS or FAIL.
Writes scale.csv there.
"""

from __future__ import annotations

import argparse
import csv
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RODSIM = [sys.executable, "-m", "rodsim"]
BUDGET_S = 180.0
TARGET_STEPS_PER_S = 100.0


CPU_S: dict[str, float] = {}  # CPU time (user + system) of each stage's process


def _stage(name: str, arguments: list[str]) -> tuple[float, str]:
    """Run one CLI stage; returns (wall s, its output). Its CPU time goes to CPU_S: on a
    shared machine the wall time also counts the time the process waited for a core."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([*RODSIM, *arguments], cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU_S[name] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode:
        raise SystemExit(f"bench_scale: {name} failed ({done.returncode}):\n{done.stderr}")
    return wall, done.stdout + done.stderr


def _run_rate(trajectory: Path) -> tuple[float, float, float]:
    """(steps/s of the stepping loop, force evaluations per step, the loop's wall s) of a
    trajectory file."""
    import h5py

    with h5py.File(trajectory, "r") as h5:
        steps, wall = int(h5.attrs["steps"]), float(h5.attrs["wall_time_s"])
        return steps / wall, float(h5.attrs["iterations_per_step"]), wall


def structure(name: str, mesh: str, scenario: str, folder: Path, *, render: bool,
              run_repeats: int = 1) -> dict:
    """Each stage once, the run ``run_repeats`` times (the median stepping rate: the
    machine is shared, and one run of a few seconds varied by 20%)."""
    folder.mkdir(parents=True, exist_ok=True)
    graph, modes = folder / f"{name}_graph.h5", folder / f"{name}_modes.h5"
    trajectory, video = folder / f"{name}_run.h5", folder / f"{name}.mp4"
    config = f"configs/structures/{name}.yaml"
    row = {"structure": name}
    row["build_s"], _ = _stage("build", ["build", mesh, "--config", config, "-o", str(graph)])
    row["modes_s"], text = _stage("modes", ["modes", str(graph), "--config", config, "-o",
                                            str(modes), "--force"])
    row["modes_report"] = text.splitlines()[0] if text else ""
    runs = []
    for _ in range(run_repeats):
        wall, _ = _stage("run", ["run", scenario, "--graph", str(graph), "--modes",
                                 str(modes), "-o", str(trajectory)])
        runs.append((*_run_rate(trajectory), wall, CPU_S.pop("run")))
    runs.sort()
    rate, evaluations, loop_s, row["run_s"], CPU_S["run"] = runs[len(runs) // 2]
    row["steps_per_second"], row["evaluations_per_step"] = rate, evaluations
    row["steps_per_second_runs"] = " ".join(f"{run[0]:.1f}" for run in runs)
    row["run_outside_loop_s"] = row["run_s"] - loop_s  # start-up, frames written, exit
    row["render_s"] = 0.0
    if render:
        row["render_s"], _ = _stage("render", ["render", str(trajectory), "--graph",
                                               str(graph), "--config", scenario, "-o",
                                               str(video)])
    row["total_s"] = row["build_s"] + row["modes_s"] + row["run_s"] + row["render_s"]
    for stage in ("build", "modes", "run", "render"):
        row[f"{stage}_cpu_s"] = CPU_S.pop(stage, 0.0)
    row["total_cpu_s"] = sum(row[f"{stage}_cpu_s"] for stage in ("build", "modes", "run",
                                                                   "render"))
    match = re.search(r"in ([0-9.]+) s \(assembly", row["modes_report"])
    row["modes_inner_s"] = float(match.group(1)) if match else float("nan")
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "bench" / "scale")
    parser.add_argument("--skip-render", action="store_true", help="koala without render")
    parser.add_argument("--mohawk", action="store_true", help="the mohawk only (no koala)")
    args = parser.parse_args()
    rows = []
    if not args.mohawk:
        rows.append(structure("koala", "configs/meshes/koala_50k.obj",
                              "configs/scenarios/koala/gravity.yaml", args.out,
                              render=not args.skip_render))
    mohawk = structure("mohawk", "configs/meshes/hair/tressfx_ratboy_mohawk_v4.polyline.obj",
                       "configs/scenarios/mohawk/gravity.yaml", args.out, render=False,
                       run_repeats=3)
    rows.append(mohawk)
    print("stage wall times through the CLI (s; fresh processes, modes recomputed)")
    for row in rows:
        print(f"  {row['structure']:7s} build {row['build_s']:6.1f}  modes {row['modes_s']:6.1f}"
              f"  run {row['run_s']:6.1f}  render {row['render_s']:6.1f}  total "
              f"{row['total_s']:6.1f}   stepping {row['steps_per_second']:7.1f} steps/s "
              f"({row['evaluations_per_step']:.2f} force evaluations/step)")
        print(f"          CPU   {row['build_cpu_s']:6.1f}        {row['modes_cpu_s']:6.1f}"
              f"      {row['run_cpu_s']:6.1f}         {row['render_cpu_s']:6.1f}        "
              f"{row['total_cpu_s']:6.1f}")
        print(f"          run outside the stepping loop (start-up, frames written) "
              f"{row['run_outside_loop_s']:.1f} s")
    if not args.mohawk:
        koala = rows[0]
        print(f"koala end to end {koala['total_s']:.0f} s wall ({koala['total_cpu_s']:.0f} s "
              f"CPU) <= {BUDGET_S:.0f} s: {koala['total_s'] <= BUDGET_S}"
              + ("" if not args.skip_render else " (no render)"))
    rate = mohawk["steps_per_second"]
    print(f"mohawk {mohawk['evaluations_per_step']:.2f} force evaluations per step (the most "
          f"a block took): {rate:.1f} steps/s, the median of runs at "
          f"{mohawk['steps_per_second_runs']} (target >= {TARGET_STEPS_PER_S:.0f}): "
          f"{'PASS' if rate >= TARGET_STEPS_PER_S else 'FAIL'}")
    with (args.out / "scale.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {args.out / 'scale.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
