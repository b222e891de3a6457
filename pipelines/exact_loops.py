"""``modal_exact`` on the report's loop scenes, against ``nonlinear_full`` at the same dt.

    python pipelines/exact_loops.py [--report outputs/report] [--out outputs/exact_loops]
                                    [--only square_frame_2.45 clamped_both_9.8 ...]

It needs a finished ``make report`` (its graphs, modes, case files and the
``nonlinear_full`` runs of ``pipelines/report_loops.py``'s scenes). For each scene it runs
``modal_exact`` in process on the report's graph and modes with the scene's scenario (the
``modal_warping`` case with its method changed), compares every frame with the stored
``nonlinear_full`` run (``rodsim.compare.node_metrics``: settled max node error over U, the
reference's largest displacement, and the RMS over time of each frame's max error over
U) and sets ``modal_warping``'s numbers from the report's own comparison beside them.
It writes OUT/exact_loops.md (the table) and OUT/exact_loops.json. A scene the method
refuses shows the refusal; one that stops shows where. Scenes run one after the other
(one process: the runs are single-threaded and the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# scene -> graph (both under the report's directory), as in pipelines/report_loops.py
SCENES = {
    "square_frame_2.45": "loop_square_frame",
    "square_frame_9.8": "loop_square_frame",
    "clamped_both_9.8": "loop_clamped_both",
    "clamped_both_98": "loop_clamped_both",
    "lattice": "loop_lattice",
    "dino_0.098": "loop_dino",
    "dino_0.98": "loop_dino",
    "helix_swinging": "loop_helix",
}
METHOD = "modal_exact"


def run_scene(report: Path, scene: str, work: Path) -> dict:
    """One scene: modal_exact's metrics (or why it has none) and modal_warping's."""
    import h5py

    from rodsim.commands.run import build_model
    from rodsim.compare import node_metrics
    from rodsim.config import load_scenario
    from rodsim.errors import InputError, SimulationError
    from rodsim.methods.registry import make_stepper
    from rodsim.scene.loads import initial_velocity
    from rodsim.simulate import simulate
    from rodsim.storage.graph_file import read_graph
    from rodsim.storage.modes_file import read_modes

    name = SCENES[scene]
    row: dict = {"scene": scene}
    warping = report / "compare" / f"e-{scene}-modal_warping--full.json"
    if warping.exists():
        numbers = json.loads(warping.read_text())
        row["modal_warping"] = {key: numbers.get(key) for key in
                                ("node_error_max_displacement",
                                 "node_error_time_rms_displacement")}
    graph = read_graph(report / "graphs" / f"{name}.h5")
    basis = read_modes(report / "modes" / f"{name}.h5", graph=graph)
    text = (report / "cases" / f"e-{scene}-modal_warping.yaml").read_text()
    case = work / f"{scene}.yaml"
    case.write_text(text.replace("method: modal_warping", f"method: {METHOD}"))
    scenario = load_scenario(case)
    started = time.perf_counter()
    frames = []
    try:
        stepper = make_stepper(METHOD, build_model(scenario, graph, basis))
        row["build_s"] = time.perf_counter() - started
        row["mode_count"] = stepper.mode_count
        row["basis"] = dict(stepper.basis.counts)
        result = simulate(stepper, stepper.initial_state(initial_velocity(scenario, graph)),
                          steps=scenario.time.steps, every=1, fields=("position",),
                          energy=False, sink=frames.append)
    except InputError as error:
        row["refused"] = str(error)
        return row
    except SimulationError as error:
        row["stopped"] = str(error)
        if len(frames) < 2:
            return row
    else:
        row["wall_s"] = result.wall_time_s
        row["ms_per_step"] = 1e3 * result.wall_time_s / result.steps
        row["updates_per_step"] = result.iterations_per_step
        row["split_steps"] = stepper.split_steps
    with h5py.File(report / "runs" / f"e-{scene}-nonlinear_full.h5", "r") as h5:
        reference_time = h5["time"][:]
        reference = h5["node/position"][:]
    times = np.array([frame.time for frame in frames])
    positions = np.array([frame.arrays["position"] for frame in frames])
    row["modal_exact"] = node_metrics(times, positions, reference_time, reference)
    return row


def _pct(value) -> str:
    return "" if value is None else f"{100 * value:.2f}%"


def table(rows: list[dict]) -> str:
    lines = ["| scene | modal_exact settled / RMS | k (modes+static+correctors) | ms a step "
             "| modal_warping settled / RMS |", "|---|---|---|---|---|"]
    for row in rows:
        warping = row.get("modal_warping") or {}
        other = (f"{_pct(warping.get('node_error_max_displacement'))} / "
                 f"{_pct(warping.get('node_error_time_rms_displacement'))}")
        if "refused" in row:
            lines.append(f"| {row['scene']} | refused: {row['refused']} | | | {other} |")
            continue
        exact = row.get("modal_exact", {})
        cell = (f"{_pct(exact.get('node_error_max_displacement'))} / "
                f"{_pct(exact.get('node_error_time_rms_displacement'))}")
        if "stopped" in row:
            cell += f" (stopped at {exact.get('compared_until_s', 0):.3g} s)"
        counts = row.get("basis", {})
        k = (f"{row.get('mode_count')} ({counts.get('modes')}+{counts.get('static')}+"
             f"{counts.get('correctors')})")
        speed = f"{row['ms_per_step']:.0f}" if "ms_per_step" in row else ""
        lines.append(f"| {row['scene']} | {cell} | {k} | {speed} | {other} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--report", type=Path, default=ROOT / "outputs" / "report")
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "exact_loops")
    parser.add_argument("--only", nargs="+", choices=sorted(SCENES), default=None)
    args = parser.parse_args(argv)
    if not (args.report / "runs").is_dir():
        print(f"{args.report}: no report runs here; run make report first", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for scene in args.only or list(SCENES):
        row = run_scene(args.report, scene, args.out)
        rows.append(row)
        print(table([row]).splitlines()[-1], flush=True)
        (args.out / "exact_loops.json").write_text(json.dumps(rows, indent=1))
    (args.out / "exact_loops.md").write_text(table(rows))
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
