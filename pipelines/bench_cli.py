"""What a user runs: ``rodsim run`` through the command line, cold and warm (``make bench``).

    .venv/bin/python pipelines/bench_cli.py [--repeats 5] [--out outputs/bench/cli.json]

Every row runs the command a user types, ``python -m rodsim run SCENARIO --graph ...
--modes ... -o ...``, as a fresh process, and times it from outside (process wall time)
or reads what it prints (the stepping loop's steps/s, frames handed over included,
their storing excluded). Medians of ``--repeats`` runs, same session:

- paper rod (32 nodes, 8 modes), gravity 9.8, mass damping 2/s, dt 1/30, 10 s (300
  steps), the scenario's default output (positions, rotations, energies every step),
  each of modal_warping, modal_chain and linear_modal:
  - cold: each run with an empty numba cache (a fresh ``NUMBA_CACHE_DIR``: a new
    machine, checkout or version); a background compile a run starts is stopped after
    it (and the line it printed checked); target 15 s (modal_warping, modal_chain), 3 s
    (linear_modal);
  - warm: the cache filled first; target 0.6 s;
- modal_chain against MuJoCo 4's flexcomp rod (``rodsim.peers.mujoco_rod``, in this
  process) per simulated second, modal_chain's from the trajectory's ``wall_time_s``
  with the default output; target 3x;
- blub_fish (10,786 nodes, 8 modes), gravity, dt 1/30, 300 steps, positions and
  rotations every step, energies at their default (on): steps/s of the stepping loop as
  ``rodsim run`` prints it (the warm cache), and of the whole process; target 1,000.

- what each stored field costs: the loop's steps/s with positions only, with rotations,
  with energies and with both (the default), every frame stored, on both scenes.

Each target prints PASS or FAIL. In-process rows (``pipelines/bench_run.py``,
``bench_peers.py``) explain where the time goes; these are the user's numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RODSIM = [sys.executable, "-m", "rodsim"]
TARGETS = {"cold": {"modal_warping": 15.0, "modal_chain": 15.0, "linear_modal": 3.0},
           "warm": {"modal_warping": 0.6, "modal_chain": 0.6, "linear_modal": 0.6}}
FISH_TARGET = 1000.0
MUJOCO_FACTOR = 3.0
PAPER_SCENARIO = """loads:
  gravity: [0.0, -9.8, 0.0]
damping: {{mass: 2.0, stiffness: 0.0}}
time: {{dt: 0.0333333333333333, duration: 10.0}}
method: {method}
"""
FISH_SCENARIO = """loads:
  gravity: [0.0, -9.8, 0.0]
damping: {mass: 1.0, stiffness: 0.0}
time: {dt: 0.0333333333333333, steps: 300}
method: modal_warping
output: {every: 1, fields: [position, rotation]}
"""
_RATE = re.compile(r"\(([0-9.e+]+) steps/s\)")
_BACKGROUND = re.compile(r"\(process (\d+),")


def _environment(cache: Path | None) -> dict:
    # Python writes its bytecode cache as a user's does (this sandbox's environment sets
    # PYTHONDONTWRITEBYTECODE, which recompiles every edited module at each start: 0.08 s).
    env = {key: value for key, value in os.environ.items()
           if key != "PYTHONDONTWRITEBYTECODE"}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    return env


def rodsim(arguments: list[str], *, cache: Path | None = None) -> tuple[float, str]:
    """Run one command; returns (process wall s, stderr + stdout). A background compile it
    started is stopped (its process group) before returning."""
    started = time.perf_counter()
    done = subprocess.run([*RODSIM, *arguments], cwd=ROOT, capture_output=True, text=True,
                          env=_environment(cache))
    wall = time.perf_counter() - started
    text = done.stderr + done.stdout
    if done.returncode:
        raise SystemExit(f"bench_cli: rodsim {' '.join(arguments)} exited "
                         f"{done.returncode}:\n{text}")
    for pid in _BACKGROUND.findall(text):
        try:
            os.killpg(int(pid), signal.SIGTERM)
        except ProcessLookupError:
            pass
    return wall, text


def build(folder: Path, name: str, mesh: str | None = None) -> tuple[Path, Path]:
    """(graph, modes) of configs/structures/NAME.yaml through the command line."""
    config = str(ROOT / "configs" / "structures" / f"{name}.yaml")
    graph, modes = folder / f"{name}.graph.h5", folder / f"{name}.modes.h5"
    rodsim(["build", *([mesh] if mesh else []), "--config", config, "-o", str(graph)])
    rodsim(["modes", str(graph), "--config", config, "-o", str(modes)])
    return graph, modes


def _run_arguments(scenario: Path, graph: Path, modes: Path, output: Path) -> list[str]:
    return ["run", str(scenario), "--graph", str(graph), "--modes", str(modes),
            "-o", str(output)]


def paper_rows(folder: Path, repeats: int) -> dict:
    """Cold and warm process walls (s) of the paper rod per method, and what the cold
    runs printed about compiling."""
    graph, modes = build(folder, "paper_rod")
    rows = {}
    for method in TARGETS["cold"]:
        scenario = folder / f"paper_{method}.yaml"
        scenario.write_text(PAPER_SCENARIO.format(method=method))
        arguments = _run_arguments(scenario, graph, modes, folder / f"paper_{method}.h5")
        cold, lines = [], set()
        for index in range(repeats):
            wall, text = rodsim(arguments, cache=Path(tempfile.mkdtemp(
                prefix=f"cold_{index}_", dir=folder)))
            cold.append(wall)
            lines.update(line for line in text.splitlines() if line.startswith("rodsim:"))
        warm_cache = folder / f"warm_{method}"
        _fill_cache(method, arguments, warm_cache)
        warm = [rodsim(arguments, cache=warm_cache)[0] for _ in range(repeats)]
        rows[method] = {"cold_s": cold, "warm_s": warm, "cold_lines": sorted(lines)}
    return rows


def _fill_cache(method: str, arguments: list[str], cache: Path) -> None:
    """Compile ``method``'s kernels into ``cache`` (nothing for the numpy methods)."""
    if method == "modal_chain":
        subprocess.run([sys.executable, "-m", "rodsim.methods.chain.warm"], cwd=ROOT,
                       check=True, capture_output=True, env=_environment(cache))
    rodsim(arguments, cache=cache)


def mujoco_row(folder: Path, repeats: int) -> dict:
    """modal_chain's loop wall per simulated s through ``rodsim run`` (default output,
    warm) and MuJoCo flexcomp's in this process, medians of ``repeats``, interleaved."""
    try:
        from rodsim.peers import mujoco_rod
        from rodsim.peers.common import paper_rod_scene
    except ImportError as error:
        return {"skipped": f"mujoco not installed ({error})"}
    import h5py

    scene = paper_rod_scene(gravity=9.8, duration=10.0)
    output = folder / "paper_modal_chain.h5"
    arguments = _run_arguments(folder / "paper_modal_chain.yaml", folder / "paper_rod.graph.h5",
                               folder / "paper_rod.modes.h5", output)
    chain, mujoco = [], []
    for _ in range(repeats):
        rodsim(arguments, cache=folder / "warm_modal_chain")
        with h5py.File(output, "r") as h5:
            chain.append(float(h5.attrs["wall_time_s"]) / 10.0)
        mujoco.append(mujoco_rod.simulate(scene, dt=1.0 / 30.0).wall_per_simulated_s)
    return {"modal_chain_s_per_s": chain, "mujoco_s_per_s": mujoco}


def fish_row(folder: Path, repeats: int) -> dict:
    """blub_fish's steps/s as ``rodsim run`` prints it, and over the whole process."""
    graph, modes = build(folder, "blub_fish", str(ROOT / "configs" / "meshes" / "blub_fish.obj"))
    scenario = folder / "fish.yaml"
    scenario.write_text(FISH_SCENARIO)
    arguments = _run_arguments(scenario, graph, modes, folder / "fish.h5")
    cache = folder / "warm_fish"
    rodsim(arguments, cache=cache)  # compiles the blocked kernels once
    loop, process = [], []
    for _ in range(repeats):
        wall, text = rodsim(arguments, cache=cache)
        loop.append(float(_RATE.findall(text)[-1]))
        process.append(300.0 / wall)
    return {"loop_steps_per_s": loop, "process_steps_per_s": process}


OUTPUTS = {"positions": "fields: [position], energy: false",
           "positions, rotations": "fields: [position, rotation], energy: false",
           "positions, energies": "fields: [position], energy: true",
           "positions, rotations, energies (default)": "fields: [position, rotation], energy: true"}


def field_rows(folder: Path, repeats: int, *, fish: bool) -> dict:
    """What each stored field costs: the stepping loop's steps/s as ``rodsim run`` prints
    it, every frame stored, for each output of ``OUTPUTS``: the paper rod with modal_chain
    and (``fish``) blub_fish with modal_warping, warm caches."""
    scenes = [("paper rod, modal_chain", PAPER_SCENARIO.format(method="modal_chain"),
               folder / "paper_rod.graph.h5", folder / "paper_rod.modes.h5",
               folder / "warm_modal_chain")]
    if fish:
        scenes.append(("blub_fish, modal_warping", FISH_SCENARIO.split("output:")[0],
                       folder / "blub_fish.graph.h5", folder / "blub_fish.modes.h5",
                       folder / "warm_fish"))
    rows = {}
    for name, base, graph, modes, cache in scenes:
        for output, text in OUTPUTS.items():
            scenario = folder / "fields.yaml"
            scenario.write_text(f"{base}output: {{every: 1, {text}}}\n")
            arguments = _run_arguments(scenario, graph, modes, folder / "fields.h5")
            rates = [float(_RATE.findall(rodsim(arguments, cache=cache)[1])[-1])
                     for _ in range(repeats)]
            rows[f"{name}: {output}"] = rates
    return rows


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def report(results: dict) -> list[str]:
    """The table and the PASS/FAIL lines."""
    lines = ["paper rod, rodsim run, default output (process wall s, median; all runs)"]
    for method, row in results["paper"].items():
        for kind in ("cold", "warm"):
            values, target = row[f"{kind}_s"], TARGETS[kind][method]
            median = statistics.median(values)
            runs = ", ".join(f"{value:.2f}" for value in values)
            lines.append(f"  {method:14s} {kind}: {median:6.2f} s  [{runs}]  target <= "
                         f"{target:g} s: {_verdict(median <= target)}")
        for line in row["cold_lines"]:
            lines.append(f"    cold run said: {line}")
    mujoco = results["mujoco"]
    if "skipped" in mujoco:
        lines.append(f"modal_chain vs MuJoCo flexcomp: {mujoco['skipped']}")
    else:
        chain, peer = (statistics.median(mujoco[key]) for key in ("modal_chain_s_per_s",
                                                                   "mujoco_s_per_s"))
        ratio = peer / chain
        lines.append(f"modal_chain (rodsim run, default output) {1e3 * chain:.3f} ms per "
                     f"simulated s vs MuJoCo flexcomp {1e3 * peer:.3f} ms: {ratio:.2f}x, "
                     f"target >= {MUJOCO_FACTOR:g}x: {_verdict(ratio >= MUJOCO_FACTOR)}")
    fish = results["fish"]
    loop, process = (statistics.median(fish[key]) for key in ("loop_steps_per_s",
                                                               "process_steps_per_s"))
    lines.append(f"blub_fish, rodsim run, positions and rotations every step, energies on: "
                 f"{loop:.0f} steps/s (stepping loop, as printed), {process:.0f} steps/s "
                 f"(whole process); target >= {FISH_TARGET:g}: {_verdict(loop >= FISH_TARGET)}")
    if results.get("fields"):
        lines.append("what each stored field costs (stepping loop, every frame stored, "
                     "median steps/s and us a step)")
        for name, rates in results["fields"].items():
            rate = statistics.median(rates)
            lines.append(f"  {name:62s} {rate:9.0f} steps/s {1e6 / rate:8.1f} us")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "bench" / "cli.json")
    parser.add_argument("--skip-fish", action="store_true")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_cli_") as name:
        folder = Path(name)
        results = {"paper": paper_rows(folder, args.repeats),
                   "mujoco": mujoco_row(folder, args.repeats),
                   "fish": (fish_row(folder, args.repeats) if not args.skip_fish else
                            {"loop_steps_per_s": [math.nan], "process_steps_per_s": [math.nan]})}
        results["fields"] = field_rows(folder, args.repeats, fish=not args.skip_fish)
    for line in report(results):
        print(line)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
