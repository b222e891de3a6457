"""Centrifugal stiffening of a spinning cantilever: each method that takes a moving support
against the Rayleigh-Ritz reference (issue 19, first must-show).

The paper rod (configs/structures/paper_rod.yaml: 0.2 m along +x, 4 mm, rho 1100, E 11 MPa,
clamped at node 0 at the origin) rides a support spinning at a constant rate Omega about
+z through the clamp (hub radius 0), from t = 0 on (``support.rotation`` with a constant
profile: the rod starts in rigid rotation, at rest in the support's frame, so nothing but
the kick excites bending). It gets a small kick: a body-frame velocity along +z
(flapwise: out of the rotation plane) or +y (lagwise: in it) in the shape of the static
deflection under a uniform load, with the slopes' rates to match, tip speed ``KICK`` m/s
(about 1e-4 m of amplitude). Every method is given it
as a world velocity, the support's rigid velocity Omega x x added (``initial.velocity``
is in world axes for every method; those that compute in the support's frame take it
back, ``rodsim.scene.supports.support_frame_velocity``). The run goes through
``rodsim.simulate`` as ``rodsim run`` does (its world positions are turned back into the
support's frame here, x_b = Q^T (x_w - p) + p), and the tip's body-frame flapwise
(lagwise) displacement gives the frequency: the least-squares fit of
c + a cos(omega t) + b sin(omega t) over the whole record, its omega found by a bounded
scalar search within a bin of the spectrum's highest peak. The reference is
``rodsim.reference.rotating_beam.rotating_frequencies`` (the exact spin to the Ritz
convergence, not the Southwell line, which at 2 omega_1 is 1.4% high flapwise).

    .venv/bin/python pipelines/southwell.py [--methods M ...] [--ratios R ...]
        [--motions flapwise lagwise] [--dt S] [--duration S] [--json OUT.json]

Prints: method, motion, Omega / omega_1, measured f, reference f, error %, the fit's
spread (``fitted_frequency``), steps/s and the run's wall time (s); a
method that refuses a moving support is listed with its message. omega_1 is the
non-rotating first circular frequency, 8.790 rad/s.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STRUCTURE = ROOT / "configs" / "structures" / "paper_rod.yaml"
METHODS = ("modal_warping", "modal_warping_edges", "linear_full", "linear_modal",
           "nonlinear_full", "modal_chain", "modal_exact")
RATIOS = (0.5, 2.0)
KICK = 2e-3  # m/s at the tip
AXIS = {"flapwise": 2, "lagwise": 1}  # body-frame component of the tip that is measured


@dataclass(frozen=True)
class Measurement:
    method: str
    motion: str
    ratio: float  # Omega / omega_1
    rate: float  # Omega, rad/s
    measured: float  # Hz (nan when refused)
    reference: float  # Hz
    error_percent: float
    spread: float  # rms residual of the one-sinusoid fit over its amplitude
    steps_per_second: float
    wall_s: float
    refused: str = ""


@dataclass
class Rod:
    """The paper rod's graph and modes, built once; L, E I, rho A and omega_1."""

    graph: object
    basis: object
    length: float
    bending_stiffness: float
    mass_per_length: float
    omega_1: float


def paper_rod(structure: Path = STRUCTURE) -> Rod:
    from rodsim.config import load_structure
    from rodsim.fem.sections import section_properties
    from rodsim.geometry.build import build_graph
    from rodsim.modal.modes import compute_modes
    from rodsim.reference import beam

    config = load_structure(structure)
    graph, _ = build_graph(config, None)
    basis, _ = compute_modes(graph, config.modes)
    positions = graph.node_position
    length = float(np.linalg.norm(positions[-1] - positions[0]))
    section = section_properties(graph.section)
    stiffness = graph.material.youngs_modulus * section.second_moment_y
    mass = graph.material.density * section.area
    omega_1 = 2.0 * math.pi * float(beam.bending_frequencies(1, length, stiffness, mass)[0])
    return Rod(graph, basis, length, stiffness, mass, omega_1)


def scenario_text(method: str, rate: float, dt: float, duration: float) -> str:
    """The scenario: constant spin ``rate`` (rad/s) about +z through the clamp, no loads
    and no damping (rate 0 still takes the moving-support path, with zero inertial loads)."""
    return (f"support:\n  rotation: {{axis: [0.0, 0.0, 1.0], rate: {rate!r}, "
            "center: [0.0, 0.0, 0.0]}\n"
            f"time: {{dt: {dt!r}, duration: {duration!r}}}\n"
            f"method: {method}\n"
            "output: {every: 1, fields: [position], energy: false}\n")


def kick_velocity(rod: Rod, motion: str) -> np.ndarray:
    """(N, 6) body-frame DOF velocities in the shape of the cantilever's static deflection
    under a uniform load, s(x) = x^2 (6 L^2 - 4 L x + x^2) / (3 L^4) (close to the first
    mode: little of the second), tip speed KICK, along +z (flapwise; slope rates about -y)
    or +y (lagwise; about +z)."""
    x = rod.graph.node_position[:, 0] - rod.graph.node_position[0, 0]
    length = rod.length
    shape = x**2 * (6 * length**2 - 4 * length * x + x**2) / (3 * length**4)
    slope = 4 * x * (3 * length**2 - 3 * length * x + x**2) / (3 * length**4)
    velocity = np.zeros((rod.graph.node_count, 6))
    if motion == "flapwise":
        velocity[:, 2], velocity[:, 4] = KICK * shape, -KICK * slope
    else:
        velocity[:, 1], velocity[:, 5] = KICK * shape, KICK * slope
    return velocity


def world_velocity(pose, positions: np.ndarray, body: np.ndarray) -> np.ndarray:
    """(N, 6) world DOF velocities of body-frame ones: the support's rigid velocity added
    (``initial.velocity`` of a body-frame velocity: every method takes world velocities)."""
    world = np.empty_like(body)
    world[:, :3] = pose.velocity_to_world(positions, body[:, :3])
    world[:, 3:] = body[:, 3:] @ pose.rotation.T + pose.angular_velocity
    return world


def fitted_frequency(times: np.ndarray, signal: np.ndarray) -> tuple[float, float]:
    """(Hz, spread): the omega of the least-squares c + a cos(omega t) + b sin(omega t),
    searched within a bin (1 / duration) of the highest peak of the Hann-windowed,
    16-fold zero-padded spectrum (at least two periods needed), and the rms of what the
    fit leaves over its amplitude hypot(a, b) (small: one clean frequency; near 0.7: the
    signal is not one sinusoid)."""
    from scipy.optimize import minimize_scalar

    duration = float(times[-1] - times[0])
    centred = signal - signal.mean()
    padded = 16 * times.size
    spectrum = np.abs(np.fft.rfft(centred * np.hanning(times.size), padded))
    spectrum[0] = 0.0
    peak = float(np.fft.rfftfreq(padded, duration / (times.size - 1))[np.argmax(spectrum)])
    if peak * duration < 2.0:
        raise ValueError(f"{peak:.3g} Hz over {duration:.3g} s: fewer than two periods; "
                         "run longer")
    guess, width = 2.0 * math.pi * peak, 2.0 * math.pi / duration

    def fit(omega: float):
        design = np.column_stack([np.ones_like(times), np.cos(omega * times),
                                  np.sin(omega * times)])
        coefficients, *_ = np.linalg.lstsq(design, signal, rcond=None)
        return coefficients, signal - design @ coefficients

    best = minimize_scalar(lambda omega: float(np.sum(fit(omega)[1] ** 2)),
                           bounds=(guess - width, guess + width), method="bounded",
                           options={"xatol": 1e-10 * guess})
    coefficients, rest = fit(float(best.x))
    spread = float(np.sqrt(np.mean(rest**2)) / np.hypot(*coefficients[1:]))
    return float(best.x) / (2.0 * math.pi), spread


def measure(rod: Rod, method: str, ratio: float, motion: str = "flapwise", *,
            dt: float = 0.002, duration: float = 4.0) -> Measurement:
    """One run: the tip's body-frame frequency of ``method`` at Omega = ratio omega_1."""
    from rodsim.commands.run import build_model
    from rodsim.config import load_scenario
    from rodsim.errors import InputError
    from rodsim.methods.registry import MODELESS_METHODS, make_stepper
    from rodsim.reference.rotating_beam import rotating_frequencies
    from rodsim.simulate import simulate

    rate = float(ratio * rod.omega_1)
    reference = float(rotating_frequencies(1, rod.length, rod.bending_stiffness,
                                           rod.mass_per_length, rate, motion=motion)[0])
    with tempfile.TemporaryDirectory(prefix="southwell_") as folder:
        path = Path(folder) / f"{method}_{ratio}.yaml"
        path.write_text(scenario_text(method, rate, dt, duration))
        scenario = load_scenario(path)
    basis = None if method in MODELESS_METHODS else rod.basis
    started = time.perf_counter()
    try:
        model = build_model(scenario, rod.graph, basis)
        stepper = make_stepper(method, model, steps=scenario.time.steps)
    except InputError as error:
        return Measurement(method, motion, ratio, rate, math.nan, reference, math.nan,
                           math.nan, math.nan, time.perf_counter() - started,
                           refused=str(error))
    motion_of = model.forcing.motion
    component = AXIS[motion]
    times, tip = [], []

    def sink(frame) -> None:
        pose = motion_of.state(frame.time)
        body = (frame.arrays["position"][-1] - pose.pivot - pose.offset) @ pose.rotation
        times.append(frame.time)
        tip.append(body[component] + pose.pivot[component])

    velocity = world_velocity(motion_of.state(0.0), rod.graph.node_position,
                              kick_velocity(rod, motion))
    result = simulate(stepper, stepper.initial_state(velocity),
                      steps=scenario.time.steps, fields=("position",), energy=False,
                      sink=sink)
    wall = time.perf_counter() - started
    measured, spread = fitted_frequency(np.array(times), np.array(tip))
    return Measurement(method, motion, ratio, rate, measured, reference,
                       100.0 * (measured / reference - 1.0), spread,
                       result.steps / max(result.wall_time_s, 1e-12), wall)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--ratios", nargs="+", type=float, default=list(RATIOS),
                        help="Omega / omega_1 (default 0.5 2)")
    parser.add_argument("--motions", nargs="+", choices=tuple(AXIS), default=["flapwise"])
    parser.add_argument("--dt", type=float, default=0.002, help="s (default 0.002)")
    parser.add_argument("--duration", type=float, default=4.0, help="s (default 4)")
    parser.add_argument("--json", type=Path, help="write the rows here too")
    args = parser.parse_args(argv)

    from rodsim.reference.rotating_beam import southwell_coefficients

    started = time.perf_counter()
    rod = paper_rod()
    for motion in args.motions:
        print(f"{motion} Southwell coefficient K_1 (Rayleigh-Ritz, hub radius 0): "
              f"{southwell_coefficients(1, motion=motion)[0]:.7f}")
    print(f"omega_1 = {rod.omega_1:.6f} rad/s (f_0 = {rod.omega_1 / (2 * math.pi):.6f} Hz); "
          f"dt {args.dt} s, {args.duration} s per run, tip kick {KICK} m/s")
    print(f"{'method':<20} {'motion':<9} {'Omega/w1':>8} {'measured Hz':>11} "
          f"{'reference Hz':>12} {'error %':>8} {'spread':>7} {'steps/s':>8} {'wall s':>7}")
    rows = []
    for method in args.methods:
        for motion in args.motions:
            for ratio in args.ratios:
                row = measure(rod, method, ratio, motion, dt=args.dt, duration=args.duration)
                rows.append(row)
                if row.refused:
                    print(f"{method:<20} {motion:<9} {ratio:8.2f} refused: {row.refused}")
                    break
                print(f"{method:<20} {motion:<9} {ratio:8.2f} {row.measured:11.5f} "
                      f"{row.reference:12.5f} {row.error_percent:+8.2f} {row.spread:7.3f} "
                      f"{row.steps_per_second:8.0f} {row.wall_s:7.1f}", flush=True)
    print(f"total {time.perf_counter() - started:.1f} s")
    if args.json:
        args.json.write_text(json.dumps([asdict(row) for row in rows], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
