"""The error-versus-run-time sweep of ``make report`` (issue 7, item 3).

    python pipelines/report_sweep.py cases --out outputs/report     # case files + cases.mk
    python pipelines/report_sweep.py collect --out outputs/report   # -> error_vs_runtime.csv

Every method that the scenario reader accepts (``rodsim.config.scenario.METHODS``) is run
on the paper rod (32 nodes, 8 modes, dt 1/30 s, mass damping 2/s, 10 s) and on variants:

- gravity 9.8 m/s^2 across the rod, one factor at a time around that baseline: the mode
  count 1, 2, 4, 8, 16, 32, 64 and all (186; modal methods only), dt 1/30 to 1/3000 s,
  8 to 256 elements; compared with the elastica (settled) and with the planar chain
  reference (``report_reference.py``, 64 links, dt 1/600 s) over time;
- gravity 4.9 and 19.6 m/s^2 and dead tip forces with P L^2 / (E I) = 1, 2, 5, 10 at the
  baseline, against the same two references;
- a small free vibration in the first mode's shape (tip speed 2 mm/s, no damping, 5 s)
  against the beam's first bending frequency, and a large one (tip speed 0.6 m/s, tip
  amplitude about 0.3 L) against the chain reference;
- an end torque of three turns (T = 6 pi G J / L, no gravity) against the exact twist,
  with 8, 16 and all modes (the torsion mode is the 9th);
- the paper's helix on its turning sphere against a converged run of modal_warping
  (64 modes, dt 1/600 s): there is no exact 3-D reference, so this measures only
  each method's distance from that run.

Frames (positions only, no energies; rotations too for the twist) are reconstructed and
stored about 30 times per simulated second (or every step when dt is longer), so the cost
of every run includes what a 30 fps viewer needs.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from report_common import (  # noqa: E402
    DT,
    LENGTH,
    MODES,
    NODES,
    Case,
    ChainReference,
    Comparison,
    bending_stiffness,
    helix_structure,
    methods,
    mode_velocity_block,
    rod_structure,
    scenario_text,
    shear_stiffness,
    tip_force_block,
    tip_torque_block,
    uses_modes,
    write_if_changed,
)

MODE_COUNTS = (1, 2, 4, 8, 16, 32, 64, "all")
STEPS_PER_SECOND = (30, 100, 300, 1000, 3000)
ELEMENTS = (8, 16, 32, 64, 128, 256)
GRAVITIES = (4.9, 9.8, 19.6)
TIP_LOADS = (1, 2, 5, 10)  # P L^2 / (E I)
TWIST_TURNS = 3
DURATION = 10.0  # s
CHAIN_ARGS = "--links 64 --dt 0.0016666666666666668"


def _dt_label(dt: float) -> str:
    return f"dt{round(1 / dt)}"


def rod_case(scene: str, method: str, *, nodes: int = NODES, modes=MODES, dt: float = DT,
             axis: str = "baseline", value="", gravity: float | None = 9.8,
             tip_load: float | None = None, references: tuple[Comparison, ...]) -> Case:
    """A paper-rod case: gravity along -y and/or a dead tip force along -y."""
    structure = rod_structure(nodes=nodes, modes=modes)
    point = ""
    if tip_load is not None:
        force = tip_load * bending_stiffness() / LENGTH**2
        point = tip_force_block(nodes - 1, (0.0, -force, 0.0))
    text = scenario_text(method=method, dt=dt, duration=DURATION,
                         gravity=None if gravity is None else (0.0, -gravity, 0.0),
                         point=point, fields="[position]", energy=False,
                         comment=f"{scene}, {method}, {axis} {value}")
    name = f"e-{scene}-{method}-n{nodes}-m{modes}-{_dt_label(dt)}"
    return Case(name=name, structure=structure, scenario=text, comparisons=references,
                tags={"sweep": "error", "scene": scene, "axis": axis, "value": str(value),
                      "method": method, "nodes": nodes, "elements": nodes - 1,
                      "modes": modes if uses_modes(method) else "all DOFs", "dt": dt})


def error_cases() -> tuple[list[Case], list[ChainReference]]:
    cases: list[Case] = []
    references: list[ChainReference] = []
    all_methods = methods()

    def static_refs(scene: str) -> tuple[Comparison, ...]:
        return (Comparison("elastica", "elastica"), Comparison("chain", ("chain", scene)))

    # Gravity scenes and the three axes around the 9.8 baseline.
    for gravity in GRAVITIES:
        scene = f"gravity_{gravity:g}"
        first = None
        for method in all_methods:
            case = rod_case(scene, method, gravity=gravity, references=static_refs(scene))
            first = first or case
            cases.append(case)
        references.append(ChainReference(scene, first.name, CHAIN_ARGS))
    for method in all_methods:
        refs = static_refs("gravity_9.8")
        if uses_modes(method):
            for modes in MODE_COUNTS:
                if modes != MODES:
                    cases.append(rod_case("gravity_9.8", method, modes=modes, axis="modes",
                                          value=modes, references=refs))
        for rate in STEPS_PER_SECOND[1:]:
            if method in ("nonlinear_full", "modal_exact") and rate > 300:
                continue  # 30,000 full steps at 1/3000 s take ~10 minutes (modal_exact's
                # ~8 at 15 ms a step, past make's RUN_TIMEOUT); nonlinear_full's dt
                # convergence is in its tests
            cases.append(rod_case("gravity_9.8", method, dt=1.0 / rate, axis="dt",
                                  value=f"1/{rate}", references=refs))
        for elements in ELEMENTS:
            if elements + 1 != NODES:
                cases.append(rod_case("gravity_9.8", method, nodes=elements + 1,
                                      axis="elements", value=elements, references=refs))
    # Tip loads.
    for load in TIP_LOADS:
        scene = f"tip_load_{load}"
        first = None
        for method in all_methods:
            case = rod_case(scene, method, gravity=None, tip_load=load,
                            references=static_refs(scene))
            first = first or case
            cases.append(case)
        references.append(ChainReference(scene, first.name, CHAIN_ARGS))
    # Free vibrations in the first mode's shape.
    for scene, amplitude, comparison in (
            ("vibration_small", 0.002, Comparison("beam", "beam")),
            ("vibration_large", 0.6, Comparison("chain", ("chain", "vibration_large")))):
        first = None
        for method in all_methods:
            text = scenario_text(method=method, dt=DT, duration=5.0, damping=(0.0, 0.0),
                                 initial=mode_velocity_block(NODES, amplitude),
                                 fields="[position]", energy=False,
                                 comment=f"{scene}: first-mode velocity {amplitude} m/s at "
                                 f"the tip, {method}")
            case = Case(name=f"e-{scene}-{method}", structure=rod_structure(),
                        scenario=text, comparisons=(comparison,),
                        tags={"sweep": "error", "scene": scene, "axis": "baseline",
                              "value": "", "method": method, "nodes": NODES,
                              "elements": NODES - 1,
                              "modes": MODES if uses_modes(method) else "all DOFs",
                              "dt": DT})
            first = first or case
            cases.append(case)
        if scene == "vibration_large":
            references.append(ChainReference(
                scene, first.name, f"{CHAIN_ARGS} --mode-velocity {amplitude!r}"))
    # Twist: an end torque of TWIST_TURNS turns about the rod's axis.
    torque = 2.0 * math.pi * TWIST_TURNS * shear_stiffness() / LENGTH
    for method in all_methods:
        for modes in ((MODES, 16, "all") if uses_modes(method) else (MODES,)):
            text = scenario_text(method=method, dt=DT, duration=DURATION,
                                 point=tip_torque_block(NODES - 1, (torque, 0.0, 0.0)),
                                 energy=False,
                                 comment=f"twist of {TWIST_TURNS} turns, {method}")
            cases.append(Case(
                name=f"e-twist-{method}-m{modes}", structure=rod_structure(modes=modes),
                scenario=text, comparisons=(Comparison("beam", "beam"),),
                tags={"sweep": "error", "scene": f"twist_{TWIST_TURNS}_turns",
                      "axis": "baseline" if modes == MODES else "modes",
                      "value": "" if modes == MODES else str(modes), "method": method,
                      "nodes": NODES, "elements": NODES - 1,
                      "modes": modes if uses_modes(method) else "all DOFs", "dt": DT}))
    # The helix on its turning sphere, against a converged modal_warping run.
    helix_reference = helix_case("modal_warping", modes=64, dt=1.0 / 600, reference=True)
    cases.append(helix_reference)
    for method in all_methods:
        cases.append(helix_case(method, modes=MODES, dt=DT, reference_name=helix_reference.name))
    return cases, references


def helix_case(method: str, *, modes: int, dt: float, reference: bool = False,
               reference_name: str = "") -> Case:
    import re

    source = (Path(__file__).resolve().parent.parent / "configs" / "scenarios" / "paper_helix"
              / "rotating_sphere.yaml").read_text()
    duration = 8.0
    steps = round(duration / dt)
    from report_common import every_for

    replaced = re.sub(r"^time: .*$", f"time: {{dt: {dt!r}, steps: {steps}}}", source,
                      flags=re.MULTILINE)
    replaced = re.sub(r"^method: .*$", f"method: {method}", replaced, flags=re.MULTILINE)
    replaced = re.sub(r"^output: .*$", f"output: {{every: {every_for(dt, steps)}, fields: "
                      "[position], energy: false}", replaced, flags=re.MULTILINE)
    replaced = re.sub(r"^render:(\n  .*)*\n?", "", replaced, flags=re.MULTILINE)
    if replaced.count(f"method: {method}") != 1 or "time: {dt" not in replaced:
        raise SystemExit("configs/scenarios/paper_helix/rotating_sphere.yaml changed layout; "
                         "update helix_case in pipelines/report_sweep.py")
    text = "# made by pipelines/report_sweep.py from paper_helix/rotating_sphere.yaml\n" + replaced
    name = f"e-helix-{method}-m{modes}-{_dt_label(dt)}"
    comparisons = () if reference else (Comparison("converged", ("run", reference_name)),)
    return Case(name=name, structure=helix_structure(modes=modes), scenario=text,
                comparisons=comparisons,
                tags={"sweep": "helix_reference" if reference else "error",
                      "scene": "helix", "axis": "baseline", "value": "", "method": method,
                      "nodes": 64, "elements": 63,
                      "modes": modes if uses_modes(method) else "all DOFs", "dt": dt})


def write(out: Path) -> None:
    from report_common import write_cases
    from report_loops import loop_cases
    from report_stability import stability_cases

    cases, references = error_cases()
    cases += loop_cases(out)
    stability = stability_cases()
    error_names = [c.name for c in cases]
    # Runs that compile every numba kernel variant into the cache before the timed sweep
    # (some compile on first use inside the stepping loop: 12 s of "wall time" measured
    # on a fresh clone): each method at dt 1/30 (a frame every step) and 1/300 (every 10th).
    warm = [c.name for c in cases if c.tags["scene"] == "gravity_9.8"
            and c.tags["nodes"] == NODES and str(c.tags["modes"]) in (str(MODES), "all DOFs")
            and c.tags["axis"] in ("baseline", "dt") and c.tags["value"] in ("", "1/300")]
    fragment = write_cases(out, cases + stability, references,
                           groups={"REPORT_WARM_RUNS": warm,
                                   "REPORT_ERROR_RUNS": error_names,
                                   "REPORT_STABILITY_RUNS": [c.name for c in stability],
                                   "REPORT_REFERENCES": [r.name for r in references]})
    tags = {case.name: case.tags for case in cases + stability}
    write_if_changed(out / "cases.json", json.dumps(tags, indent=1, sort_keys=True) + "\n")
    write_if_changed(out / "cases.mk", fragment)
    print(f"report cases: {len(cases)} error-sweep runs, {len(stability)} stability runs, "
          f"{len(references)} chain references, methods {', '.join(methods())}")


# -- collect -------------------------------------------------------------------------------
COLUMNS = ("case", "sweep", "scene", "axis", "value", "method", "elements", "modes", "dt",
           "status", "wall_per_simulated_s", "wall_time_s", "settled_tip_error",
           "tip_rms_error", "centreline_rms_error", "centreline_rms_time_error",
           "chain_settled_tip_error", "edge_length_change_max", "edge_length_change_final",
           "tail_swing", "frequency_hz", "reference_frequency_hz", "frequency_error",
           "twist_error", "node_error_max_displacement", "node_error_time_rms_displacement",
           "node_error_max_diagonal", "rotation_error_max_rad", "reference_displacement_max_m",
           "reference", "message")
NODE_KEYS = ("node_error_max_displacement", "node_error_time_rms_displacement",
             "node_error_max_diagonal", "rotation_error_max_rad",
             "reference_displacement_max_m")


def _run_message(log: Path) -> str:
    """The last line of a failed run's log: its refusal or divergence message."""
    if not log.exists():
        return ""
    lines = [line.strip() for line in log.read_text(errors="replace").splitlines()
             if line.strip()]
    return lines[-1][:300] if lines else ""


def _reference_ran(out: Path, scene: str) -> bool:
    """Whether the nonlinear_full run of a loop scene completed."""
    rc = out / "runs" / f"e-{scene}-nonlinear_full.rc"
    return rc.exists() and rc.read_text().strip() == "0"


def _run_attributes(path: Path) -> dict:
    """The cost of a run from its trajectory: wall time of the stepping loop, per
    simulated second."""
    import h5py

    if not path.exists():
        return {}
    with h5py.File(path, "r") as handle:
        wall = float(handle.attrs.get("wall_time_s", math.nan))
        time = handle["time"][()]
    duration = float(time[-1] - time[0]) if time.size > 1 else math.nan
    return {"wall_time_s": wall, "wall_per_simulated_s": wall / duration}


def collect(out: Path) -> None:
    """Merge every case's compare JSON files into error_vs_runtime.csv (one row per run)."""
    tags = json.loads((out / "cases.json").read_text())
    rows = []
    for name, tag in sorted(tags.items()):
        if tag["sweep"] not in ("error", "loops"):
            continue
        row = {key: tag.get(key, "") for key in COLUMNS}
        row["case"] = name
        rc_path = out / "runs" / f"{name}.rc"
        rc = rc_path.read_text().strip() if rc_path.exists() else "missing"
        row["status"] = {"0": "ok", "1": "diverged", "2": "refused",
                         "124": "timeout"}.get(rc, f"exit {rc}")
        if rc != "0":
            row["message"] = _run_message(out / "runs" / f"{name}.log")
        if tag["sweep"] == "loops" and rc == "0":  # its own cost, whether compared or not
            attributes = _run_attributes(out / "runs" / f"{name}.h5")
            row.update(attributes)
        references = []
        for path in sorted((out / "compare").glob(f"{name}--*.json")):
            label = path.stem.split("--", 1)[1]
            result = json.loads(path.read_text())
            if "run_failed" in result or "compare_failed" in result:
                continue
            if label == "full" and not _reference_ran(out, tag["scene"]):
                continue  # a failed full run's frames are no reference
            references.append(label)
            for key in ("wall_per_simulated_s", "wall_time_s", "edge_length_change_max",
                        "edge_length_change_final", "tail_swing"):
                row[key] = result.get(key)
            if label == "chain" and "elastica" in {p.stem.split("--", 1)[1] for p in
                                                   (out / "compare").glob(f"{name}--*.json")}:
                # The elastica gives the settled error; the chain adds the error over time.
                row["chain_settled_tip_error"] = result.get("settled_tip_error")
                for key in ("tip_rms_error", "centreline_rms_time_error"):
                    row[key] = result.get(key)
                continue
            for key in ("settled_tip_error", "tip_rms_error", "centreline_rms_error",
                        "centreline_rms_time_error", "frequency_hz", "reference_frequency_hz",
                        "frequency_error", "twist_error", *NODE_KEYS):
                if result.get(key) is not None:
                    row[key] = result[key]
        row["reference"] = "+".join(references)
        rows.append(row)
    path = out / "error_vs_runtime.csv"
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    failed = sum(row["status"] != "ok" for row in rows)
    print(f"{path}: {len(rows)} runs ({failed} not ok)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("cases", "collect"))
    parser.add_argument("--out", type=Path, default=Path("outputs/report"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.action == "cases":
        write(args.out)
    else:
        collect(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
