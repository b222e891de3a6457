"""``python -m rodsim.methods.chain.warm``: compile every ``modal_chain`` kernel a run calls
into numba's cache, on a 4-node rod (the argument types, and so the compiled code, are
those of any run), then build the ahead-of-time module from them
(``rodsim.methods.ahead``). ``rodsim.methods.chain.kernels`` starts it in the background when a
run finds the cache without them; ``make setup`` may too. Prints the time it took.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

STRUCTURE = """geometry: {line: {start: [0, 0, 0], end: [0.1, 0, 0], nodes: 4}}
section: {shape: circle, diameter: 0.004}
material: {density: 1100.0, youngs_modulus: 11.0e6}
constraints: [{nodes: [0], fix: all}]
modes: {count: 2}
"""
SCENARIO = """loads:
  gravity: [0, -9.8, 0]
  point: [{nodes: [3], force: [0, 0, 0.001], frame: node}]
time: {dt: 0.01, steps: 3}
method: modal_chain
"""


def warm() -> float:
    """Compile the kernels (those cached already are loaded); returns the seconds taken."""
    from rodsim.commands.run import build_model
    from rodsim.config import load_scenario, load_structure
    from rodsim.geometry.build import build_graph
    from rodsim.methods.chain.stepper import ChainStepper
    from rodsim.modal.modes import compute_modes

    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="rodsim_warm_") as folder:
        (Path(folder) / "rod.yaml").write_text(STRUCTURE)
        (Path(folder) / "scenario.yaml").write_text(SCENARIO)
        structure = load_structure(Path(folder) / "rod.yaml")
        scenario = load_scenario(Path(folder) / "scenario.yaml")
    graph, _ = build_graph(structure, None)
    basis, _ = compute_modes(graph, structure.modes)
    stepper = ChainStepper(build_model(scenario, graph, basis), kernels="numba")
    velocity = np.zeros((graph.node_count, 6))
    velocity[1:, 2] = 0.01
    state = stepper.initial_state(velocity)
    stepper.plan_steps(3)
    for _ in range(3):
        state = stepper.step(state)
        stepper.positions_and_velocities(state, with_velocity=True)
        stepper.rotations(state)
        stepper.kinetic_energy(state)
    stepper.block_steps = 1  # single steps (time-varying loads, split steps) too
    stepper.step(state)
    return time.perf_counter() - started


def main() -> None:
    """Compile (or load) the kernels, then build the ahead-of-time module from them."""
    from rodsim.methods.chain.kernels import build_ahead

    print(f"modal_chain kernels ready in {warm():.1f} s", flush=True)
    started = time.perf_counter()
    path = build_ahead()
    took = time.perf_counter() - started
    print(f"modal_chain's ahead-of-time module {path} built in {took:.1f} s" if path
          else f"modal_chain's ahead-of-time module failed to build ({took:.1f} s)")


if __name__ == "__main__":
    main()
