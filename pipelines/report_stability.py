"""The stability sweep of ``make report`` (issue 7, item 4).

    python pipelines/report_stability.py evaluate --out outputs/report   # -> stability.csv
    python pipelines/report_stability.py run --method modal_chain --out /tmp/sweep  # one method

The cases (``stability_cases``, written by ``report_sweep.py cases``) vary one factor
at a time around a baseline: the paper rod (32 nodes, 8 modes) under gravity 9.8 m/s^2,
dt 1/30 s, mass damping 4/s, 8 s. Every case runs with every method, and once more at
dt = 1/1000 s (the "small-dt run"). Criteria per run:

- finite: the run completed (no divergence) and every stored position is finite;
- energy: kinetic + strain never rises above the start plus the work the loads put in,
  W(t) = -(gravity potential change) + F . (displacement) of constant dead point loads
  (+ T . rotation for torques); allowed: ENERGY_TOLERANCE of the energies involved;
- same state: at the last common time the largest node distance to the small-dt run
  (/ L) and the largest difference of node rotation vectors (rad) are at most
  STATE_TOLERANCE (judged where the small-dt run has settled; where it still moves, the
  distance is shown but not judged).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from report_common import (  # noqa: E402
    DENSITY,
    DIAMETER,
    LENGTH,
    MODES,
    NODES,
    REFERENCE_METHOD,
    YOUNG,
    Case,
    rod_structure,
    scenario_text,
    shear_stiffness,
    tip_torque_block,
)

BASE_DT = 1.0 / 30.0
SMALL_DT = 1e-3  # s: the comparison run of every case
DURATION = 8.0  # s: with mass damping 4/s the paper rod's swing decays by e^-16
MAX_STEPS = 50_000  # cases with tiny dt run shorter (compared at their end)
BASE_DAMPING = (4.0, 0.0)
# Energy: rounding of sums over a few hundred frames is ~1e-12 of the energies; the
# modal_warping model is not exactly conservative (the closed-form warp's positions are
# not the integral of its velocities), so a small model error is allowed on top.
ENERGY_TOLERANCE = 1e-3
# State: the settled states of a method at dt and at 1/1000 s; a settled run of a
# convergent method agrees to far better than this (its static fixed point does not
# depend on dt), a limit cycle or a wrong equilibrium does not.
STATE_TOLERANCE = 1e-3
SETTLED = 1e-4  # tail swing of the small-dt run (/ L over the last fifth) counted as settled


def _tiny_gravity() -> float:
    """Gravity (m/s^2) whose linear tip rotation w L^3 / (6 E I) is 1e-9 rad."""
    from report_common import bending_stiffness

    weight = DENSITY * math.pi * DIAMETER**2 / 4.0
    return 1e-9 * 6.0 * bending_stiffness() / (weight * LENGTH**3)


def _axes() -> list[tuple[str, str, dict]]:
    """(axis, value label, parameters) of every case, the baseline included once per axis."""
    twist = 2.0 * math.pi * shear_stiffness() / LENGTH  # N m per turn
    entries: list[tuple[str, str, dict]] = []
    # Three values besides the baseline per axis: the extremes the issue names and one
    # between (each value costs a run and a small-dt run of every method).
    for young in (1e3, 1e5, YOUNG, 2e11):
        entries.append(("youngs_modulus", f"{young:g} Pa", {"young": young}))
    for factor in (0.01, 1, 100, 1000):
        entries.append(("density", f"x{factor:g}", {"density": DENSITY * factor}))
    for gravity in (0.0, 9.8, 100.0, 1000.0):
        entries.append(("gravity", f"{gravity:g} m/s^2", {"gravity": gravity}))
    for dt, label in ((0.1, "1/10"), (BASE_DT, "1/30"), (1e-4, "1e-4"), (1e-5, "1e-5")):
        entries.append(("dt", f"{label} s", {"dt": dt}))
    for diameter in (5e-5, 5e-4, DIAMETER, LENGTH / 5):
        entries.append(("diameter", f"{diameter * 1e3:g} mm", {"diameter": diameter}))
    for nodes in (2, NODES, 100, 10000):
        entries.append(("nodes", str(nodes), {"nodes": nodes}))
    for mass, stiffness, label in ((0.0, 0.0, "none"), (4.0, 0.0, "mass 4"),
                                   (400.0, 0.0, "mass 400 (overdamped)"),
                                   (4.0, 0.01, "mass 4 + stiffness 0.01")):
        entries.append(("damping", label, {"damping": (mass, stiffness)}))
    entries.append(("free_floating", "falling", {"clamped": False, "modes": 14}))
    entries.append(("free_floating", "spinning 1 turn/s", {
        "clamped": False, "modes": 14, "gravity": 0.0, "damping": (0.0, 0.0),
        "spin": 2.0 * math.pi}))
    for turns, gravity in ((3, 0.0), (10, 0.0), (3, 9.8)):
        entries.append(("twist", f"{turns} turns" + (" + gravity" if gravity else ""),
                        {"torque": turns * twist, "gravity": gravity, "modes": 16}))
    entries.append(("tiny_rotation", "gravity: 1e-9 rad", {"gravity": _tiny_gravity()}))
    entries.append(("tiny_rotation", "torque: 1e-9 rad", {
        "torque": 1e-9 / (2.0 * math.pi) * twist, "gravity": 0.0, "modes": 16}))
    return entries


DEFAULTS = {"young": YOUNG, "density": DENSITY, "gravity": 9.8, "dt": BASE_DT,
            "diameter": DIAMETER, "nodes": NODES, "damping": BASE_DAMPING, "clamped": True,
            "modes": MODES, "torque": 0.0, "spin": 0.0}


def _case(method: str, parameters: dict, *, dt: float | None = None) -> Case:
    """The run of ``method`` with ``parameters`` (DEFAULTS otherwise), named by what differs
    from the baseline, so that equal runs on different axes are one run."""
    p = {**DEFAULTS, **parameters}
    if dt is not None:
        p["dt"] = dt
    structure = rod_structure(nodes=p["nodes"], modes=p["modes"], diameter=p["diameter"],
                              density=p["density"], young=p["young"], clamped=p["clamped"])
    duration = min(DURATION, MAX_STEPS * p["dt"])
    point = (tip_torque_block(p["nodes"] - 1, (p["torque"], 0.0, 0.0)) if p["torque"] else "")
    initial = ""
    if p["spin"]:
        initial = ("initial:\n  velocity:\n    - {angular_velocity: [0.0, 0.0, "
                   f"{p['spin']!r}], center: [{LENGTH / 2!r}, 0.0, 0.0]}}")
    gravity = (0.0, -p["gravity"], 0.0) if p["gravity"] else None
    differs = {k: v for k, v in p.items() if v != DEFAULTS[k]
               and k not in ("young", "density", "diameter", "nodes", "modes", "clamped")}
    text = scenario_text(method=method, dt=p["dt"], duration=duration, gravity=gravity,
                         point=point, damping=p["damping"], initial=initial,
                         fields="[position, rotation]",
                         comment=f"stability: {differs or 'baseline'}, {method}")
    key = "_".join(f"{k}{v:.4g}" if isinstance(v, float) else f"{k}{v}"
                   for k, v in sorted(differs.items()))
    name = f"s-{structure.name}-{key or 'base'}-{method}"
    for old, replacement in ((" ", ""), ("(", ""), (")", ""), (",", "_")):
        name = name.replace(old, replacement)
    weight = p["density"] * math.pi * p["diameter"] ** 2 / 4.0 * p["gravity"]  # N/m
    bending = p["young"] * math.pi * p["diameter"] ** 4 / 64.0
    return Case(name=name, structure=structure, scenario=text,
                tags={"sweep": "stability", "method": method, "dt": p["dt"],
                      "duration": duration, "length": LENGTH, "tip_torque": p["torque"],
                      "tip_node": p["nodes"] - 1,
                      # w L^3 / (E I): 7.8 for the paper rod at 9.8 m/s^2 (tip 0.56 L down)
                      "load_ratio": weight * LENGTH**3 / bending,
                      "structure": structure.name,
                      # the continuum's first bending frequency (Hz), to check the modes
                      "beam_f1": (1.8751040687119611**2 / (2 * math.pi * LENGTH**2)
                                  * math.sqrt(bending / (weight / p["gravity"]))
                                  if p["clamped"] and p["gravity"] else None)})


def _pairs():
    """(axis, value label, method, run, small-dt run) of every row of the table."""
    from report_common import methods

    for axis, label, parameters in _axes():
        # nonlinear_full is the reference here, not a subject: its own stability is in its
        # tests (energy balance, refusal of an unconverged step), and some of these cases
        # (10,000 nodes, 50,000 steps) would take it an hour. modal_exact (issue 17, first
        # landing) steps in Python at 15-110 ms: those cases would take it hours too.
        for method in (m for m in methods() if m not in (REFERENCE_METHOD, "modal_exact")):
            yield (axis, label, method, _case(method, parameters),
                   _case(method, parameters, dt=SMALL_DT))


def stability_cases() -> list[Case]:
    """Every stability run and small-dt run, each once."""
    cases: dict[str, Case] = {}
    for _, _, _, case, small in _pairs():
        cases.setdefault(case.name, case)
        cases.setdefault(small.name, small)
    return list(cases.values())


# -- evaluate --------------------------------------------------------------------------------
# Known causes of failures: (key, methods, failed criterion, condition on the measured row,
# cause). A failure that no rule matches is listed as unexplained in the report. Each
# condition checks the evidence the cause rests on, so a new failure of another kind
# does not get an old explanation.
WARPING = ("modal_warping", "modal_warping_edges")
ALPHA = ("linear_full", "modal_chain")  # generalized-alpha steppers
CAUSES: tuple[tuple[str, tuple[str, ...], str, Callable[[dict], bool], str], ...] = (
    ("C1", WARPING, "energy",
     lambda r: abs(_number(r.get("model_energy_balance"))) <= 1e-9
     and _number(r.get("load_ratio")) >= 100.0,
     "The warping model is not conservative. Its own balance (kinetic + strain = start + "
     "work of the rotated modal forces - damping) holds to rounding (column "
     "model_energy_balance), but x = x0 + R~(w) U q is not the integral of the velocities "
     "R U q' through which the forces act, so gravity does less work on the reconstructed "
     "positions than the modes receive. It shows when the rod hangs nearly straight down: "
     "w L^3 / (E I) >= 100 (7.8 for the paper rod at 9.8 m/s^2, which passes)."),
    ("C2", (*WARPING, "modal_chain"), "finite",
     lambda r: "ran away" in r.get("message", "") and r.get("small_dt_complete") is True,
     "The step's Newton iteration does not converge once one step turns nodes by about a "
     "radian or more (modal_warping: the end-of-step force rotation, 8 iterations). "
     "Gravity 1000 turns the tip by 1.8-1.9 rad in the first step (measured). modal_chain "
     "completes gravity 1000 since its predictor is capped to the Newton update's largest "
     "joint turn (newton._cap_predictor); the sudden 3-turn torque with gravity, which "
     "swings the 72 Hz torsion mode between 0 and 6 turns from step to step and so turns "
     "gravity in the node frames, still leaves every step short of its tolerance at "
     "dt = 1/30. The unconverged step is kept and the energy grows; the same case at "
     "dt 1e-3 s completes."),
    ("C3", ("modal_warping_explicit",), "energy",
     lambda r: abs(_number(r.get("model_energy_balance"))) <= 1e-9,
     "The explicit method rotates the loads by the frames of the step's start: the lagging "
     "force does work on the modes that the loads do not do on the positions (its own "
     "account holds to rounding), the energy pump behind the limit cycle SPEC names; in the "
     "hanging cases (w L^3 / E I >= 100) C1 adds to it."),
    ("C4", ("modal_warping_explicit",), "state",
     lambda r: True,
     "The lag of the explicit force rotation (C3): at this dt the run settles elsewhere, or "
     "keeps cycling, than at dt 1e-3 s."),
    ("C5", ALPHA, "energy",
     lambda r: abs(_number(r.get("model_energy_balance")) - _number(r.get("energy_excess")))
     <= 1e-6,
     "Generalized-alpha with spectral radius 0.5 (the default) overshoots in the first step "
     "of a suddenly applied load on modes with omega dt >> 1 (the 72 Hz torsion mode under "
     "an end torque, a steel rod's bending modes): the integrator's own energy account "
     "exceeds the work, then its numerical damping removes the excess and the state "
     "converges. Measured on the 3-turn twist with linear_full: the peak mechanical energy "
     "exceeds the work by 11.7 times the work at spectral_radius 0.5, by 0 at 1 (Newmark). "
     "modal_chain's 3-turn twist: 0.705 J of kinetic and strain energy after the first "
     "step against 0.271 J of work (the torque's turns counted along the rod, equal to the "
     "method's own account), the settled state 8.7e-7 L from the dt 1e-3 s run."),
    ("C6", ("modal_chain",), "finite",
     lambda r: "ran away" in r.get("message", "") and r.get("small_dt_complete") is False,
     "modal_chain diverged within 16 to 32 steps at every dt under an end torque about the "
     "rod axis (0.1 to 10 turns) until its predictor was capped: the extrapolated "
     "acceleration put the stiff, light torsion coordinates 142-711 rad a joint from the "
     "solution, more than Newton's 0.5 rad-an-update turn limit could bring back, and "
     "rounding-level bending in the torsion modes seeded the buckling so large a dead end "
     "torque causes (3 turns is T L / E I = 12.6; nonlinear_full kicked by 1e-6 rad/s "
     "buckles too; the basis now keeps a straight rod's twist and bending apart). A case "
     "listed here is a new instance."),
)


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _load(path: Path):
    from rodsim.storage.trajectory_file import read_trajectory

    try:
        return read_trajectory(path)
    except Exception:  # noqa: BLE001 - a missing or broken file is a failed run here
        return None


def _message(out: Path, name: str) -> str:
    """The last line that rodsim run wrote about a failure."""
    log = out / "runs" / f"{name}.log"
    if not log.exists():
        return ""
    lines = [line for line in log.read_text().splitlines() if line.strip()]
    marked = [line for line in lines if line.startswith("rodsim run")]
    return (marked or lines or [""])[-1]


def evaluate_case(out: Path, axis: str, label: str, case: Case, small: Case) -> dict:
    """One row of stability.csv: the criteria of ``case`` against its small-dt run."""
    import numpy as np

    from rodsim.compare import energy_excess, interpolate_in_time, point_load_work, tail_swing

    tags = case.tags
    row = {"case": case.name, "axis": axis, "value": label, "method": tags["method"],
           "dt": tags["dt"]}
    rc_path = out / "runs" / f"{case.name}.rc"
    rc = rc_path.read_text().strip() if rc_path.exists() else "missing"
    run = _load(out / "runs" / f"{case.name}.h5")
    finite = bool(rc == "0" and run is not None and run.complete
                  and np.isfinite(run.node_position).all())
    row.update({"exit": rc, "finite": finite, "load_ratio": tags["load_ratio"],
                "message": "" if rc == "0" else _message(out, case.name)[:300]})
    row["modes_f1_error"] = _modes_error(out, tags)
    if rc == "2":  # the method refused the input (outside its scope): nothing to judge
        row.update({"finite": None, "energy_ok": None, "state_ok": None, "passed": None})
        return row
    if run is None or run.frame_count < 2:
        row.update({"energy_ok": False, "state_ok": None, "passed": False})
        return row
    length = tags["length"]
    energy = run.energy
    mechanical = energy["kinetic"] + energy["strain"]
    work = -(energy["gravity"] - energy["gravity"][0])
    if tags["tip_torque"]:
        node = np.array([tags["tip_node"]])
        # along the rod from its clamp (node 0): a sudden torque turns the tip by up to
        # pi between frames, too far to count the turns in time
        work = work + point_load_work(run.node_position, run.node_rotation, node,
                                      np.zeros((1, 3)),
                                      np.array([[tags["tip_torque"], 0.0, 0.0]]),
                                      path=np.arange(tags["tip_node"] + 1))
    with np.errstate(all="ignore"):
        physical = energy_excess(mechanical, work)
        model = energy_excess(mechanical, energy["work"])
        swing = tail_swing(run.time, run.node_position[:, -1], length,
                           window=0.2 * run.time[-1])
    energy_ok = bool(np.isfinite(physical.relative_excess)
                     and physical.relative_excess <= ENERGY_TOLERANCE)
    row.update({"energy_excess": physical.relative_excess,
                "model_energy_balance": model.relative_excess, "energy_ok": energy_ok,
                "tail_swing": swing})
    state_ok = None
    other = None if small.name == case.name else _load(out / "runs" / f"{small.name}.h5")
    row["small_dt_complete"] = bool(other is not None and other.complete)
    if other is not None and other.complete and finite:
        until = min(run.time[-1], other.time[-1])
        at = np.array([until])
        here = interpolate_in_time(run.time, run.node_position, at)[0]
        there = interpolate_in_time(other.time, other.node_position, at)[0]
        distance = float(np.max(np.linalg.norm(here - there, axis=1))) / length
        if run.node_rotation is not None and other.node_rotation is not None:
            turned = (interpolate_in_time(run.time, run.node_rotation, at)[0]
                      - interpolate_in_time(other.time, other.node_rotation, at)[0])
            distance = max(distance, float(np.max(np.linalg.norm(turned, axis=1))))
        kept = other.time <= until * (1 + 1e-12)
        settled = tail_swing(other.time[kept], other.node_position[kept, -1], length,
                             window=0.2 * until) <= SETTLED
        row.update({"state_distance": distance, "small_dt_settled": settled})
        if settled:
            state_ok = distance <= STATE_TOLERANCE
    elif small.name != case.name:
        row["small_dt_settled"] = "small-dt run failed" if other is None or not other.complete \
            else None
    row["state_ok"] = state_ok
    row["passed"] = bool(finite and energy_ok and state_ok is not False)
    return row


def _modes_error(out: Path, tags: dict) -> float | None:
    """The modes file's lowest frequency / the beam's first bending frequency - 1 (a mesh
    with 32 Hermite elements is within 1e-6 of the beam; an ill-conditioned solve is not)."""
    import h5py

    path = out / "modes" / f"{tags['structure']}.h5"
    if tags.get("beam_f1") is None or not path.exists():
        return None
    try:
        with h5py.File(path, "r", locking=False) as h5:
            return float(h5["mode/frequency"][0]) / tags["beam_f1"] - 1.0
    except (OSError, KeyError):
        return None


def failed_criteria(row: dict) -> list[str]:
    """The criteria a row failed: finite, energy, state."""
    return [name for name, key in (("finite", "finite"), ("energy", "energy_ok"),
                                   ("state", "state_ok")) if row.get(key) is False]


def cause_of(row: dict) -> str:
    """The keys of the causes of every failed criterion of ``row`` ("C1; C3"); "" when
    one criterion has none."""
    found = []
    for criterion in failed_criteria(row):
        if criterion == "energy" and row.get("finite") is False:
            continue  # a diverged run's energy is explained by its divergence
        for key, methods, kind, condition, _ in CAUSES:
            if row["method"] in methods and kind == criterion and condition(row):
                found.append(key)
                break
        else:
            return ""
    return "; ".join(dict.fromkeys(found))


COLUMNS = ("axis", "value", "method", "dt", "load_ratio", "passed", "finite", "energy_ok",
           "state_ok", "energy_excess", "model_energy_balance", "state_distance",
           "small_dt_settled", "small_dt_complete", "tail_swing", "modes_f1_error", "exit",
           "message", "cause", "case")


def evaluate(out: Path) -> None:
    rows = []
    for axis, label, _, case, small in _pairs():
        row = evaluate_case(out, axis, label, case, small)
        row["cause"] = "" if row["passed"] is not False else cause_of(row)
        rows.append(row)
    path = out / "stability.csv"
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in COLUMNS})
    failed = [r for r in rows if r["passed"] is False]
    unexplained = [r for r in failed if not r["cause"]]
    print(f"{path}: {len(rows)} runs, {len(failed)} failed, {len(unexplained)} unexplained")


def run_method(out: Path, method: str, timeout: int, only: str | None) -> None:
    """Write and run one method's cases (and their small-dt runs) as ``make report`` does
    (``rodsim build / modes / run``), then print their rows; ``only``: a substring of the
    axis or value labels to keep. Run outputs go to ``out`` (not the report's)."""
    import os
    import subprocess

    from report_common import ROOT, write_if_changed

    rodsim = str(Path(sys.executable).with_name("rodsim"))
    pairs = [p for p in _pairs() if p[2] == method
             and (only is None or only in p[0] or only in p[1])]
    done: set[str] = set()
    rows = []
    for axis, label, _, case, small in pairs:
        for run in (case, small):
            if run.name in done:
                continue
            done.add(run.name)
            structure = out / "structures" / f"{run.structure.name}.yaml"
            write_if_changed(structure, run.structure.text)
            scenario = out / "cases" / f"{run.name}.yaml"
            write_if_changed(scenario, run.scenario)
            graph = out / "graphs" / f"{run.structure.name}.h5"
            modes = out / "modes" / f"{run.structure.name}.h5"
            for path, command in ((graph, [rodsim, "build", "--config", str(structure)]),
                                  (modes, [rodsim, "modes", str(graph), "--config",
                                           str(structure)])):
                if not path.exists():
                    path.parent.mkdir(parents=True, exist_ok=True)
                    subprocess.run([*command, "-o", str(path)], check=True, cwd=ROOT,
                                   capture_output=True)
            runs = out / "runs"
            runs.mkdir(parents=True, exist_ok=True)
            (runs / f"{run.name}.h5").unlink(missing_ok=True)
            with (runs / f"{run.name}.log").open("w") as log:
                try:
                    rc = subprocess.run(
                        [rodsim, "run", str(scenario), "--graph", str(graph), "--modes",
                         str(modes), "-o", str(runs / f"{run.name}.h5")], cwd=ROOT,
                        stdout=log, stderr=subprocess.STDOUT, timeout=timeout,
                        env={**os.environ, "RODSIM_BACKGROUND_COMPILE": "0"}).returncode
                except subprocess.TimeoutExpired:
                    rc = 124
            (runs / f"{run.name}.rc").write_text(f"{rc}\n")
        row = evaluate_case(out, axis, label, case, small)
        row["cause"] = "" if row["passed"] is not False else cause_of(row)
        rows.append(row)
        print(f"{axis:14s} {label:26s} passed={row['passed']!s:5s} "
              f"failed={','.join(failed_criteria(row)) or '-':12s} exit={row['exit']} "
              f"small_dt_complete={row.get('small_dt_complete')} "
              f"{row.get('message', '')[:110]}", flush=True)
    passed = sum(r["passed"] is True for r in rows)
    refused = sum(r["passed"] is None for r in rows)
    print(f"{method}: {passed} of {len(rows)} passed, {refused} refused")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("evaluate", "run"))
    parser.add_argument("--out", type=Path, default=Path("outputs/report"))
    parser.add_argument("--method", help="run: the method whose cases to run")
    parser.add_argument("--only", help="run: keep the cases whose axis or value has this")
    parser.add_argument("--timeout", type=int, default=300, help="run: seconds per run")
    args = parser.parse_args(argv)
    if args.action == "run":
        if not args.method:
            parser.error("run needs --method")
        run_method(args.out, args.method, args.timeout, args.only)
    else:
        evaluate(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
