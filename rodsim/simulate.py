"""The run loop: steps any ``Stepper`` (``rodsim.methods.base``), hands frames to a sink,
checks for divergence, checkpoints and stops on request.

It knows methods only through the protocol: it imports none of them (the run command asks
``rodsim.methods.registry`` for the stepper). With a moving support, a stepper computes in
the support body's frame and ``simulate`` turns what it stores into world positions,
rotations and velocities.
"""

from __future__ import annotations

import math
import time as clock
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rodsim.blas_threads import with_one_blas_thread
from rodsim.errors import SimulationError
from rodsim.methods.base import State, Stepper
from rodsim.scene.loads import Forcing

__all__ = ["ENERGY_NAMES", "Checkpoint", "Frame", "RunResult", "simulate"]


@dataclass(frozen=True)
class Frame:
    """One stored frame: ``time`` s, ``arrays`` field -> (N, 3) in world axes, ``energy``."""

    time: float
    arrays: dict
    energy: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RunResult:
    """What ``simulate`` did: steps taken, frames stored, the loop's wall time and the CPU
    time of its thread (s, less the sink's wall time for both), the final state, and the
    implicit solver's statistics."""

    steps: int
    frame_count: int
    wall_time_s: float
    state: State
    unconverged_steps: int = 0
    iterations_per_step: float = 0.0
    interrupted: bool = False
    cpu_time_s: float = 0.0


@dataclass(frozen=True)
class Checkpoint:
    """What continues a run exactly where it stood after ``step`` steps: the stepper's
    ``state`` (q, q_dot, work, the force history of the Newton warm start, q_ddot) and the
    loop's running totals: ``start_energy`` (J) the divergence check compares with, the
    solver statistics and the loop's wall and CPU (thread) time so far (s). Supports and
    load profiles are functions of ``state.time``, so they need nothing more."""

    step: int
    state: State
    start_energy: float
    unconverged_steps: int = 0
    iteration_count: int = 0
    wall_time_s: float = 0.0
    cpu_time_s: float = 0.0


ENERGY_NAMES = ("kinetic", "strain", "gravity", "work")


class _Gravity:
    """The gravity potential of a stored frame, -s(t) (F . (x - x0) + M . w) with F and M
    the consistent load's forces and moments (N, N m) and s(t) its profile: two dot
    products a frame (3 N long), and the rotations only when the load has moments (the
    chain's has none); a stepper's own ``gravity_energy(state)`` where it has the exact
    potential (``nonlinear_full``)."""

    def __init__(self, stepper: Stepper) -> None:
        self.exact = getattr(stepper, "gravity_energy", None)  # a method's exact potential
        forcing: Forcing = stepper.forcing
        load = np.asarray(forcing.gravity_load, dtype=np.float64)
        self.profile = forcing.gravity_profile
        self.forces = np.ascontiguousarray(load[:, :3]).ravel()
        self.at_rest = float(self.forces @ np.asarray(stepper.rest, dtype=np.float64).ravel())
        self.moments = (np.ascontiguousarray(load[:, 3:]).ravel()
                        if np.any(load[:, 3:]) and self.exact is None else None)

    def potential(self, state: State, positions: np.ndarray, rotations) -> float:
        if self.exact is not None:
            return self.exact(state)
        work = float(self.forces @ positions.ravel()) - self.at_rest
        if self.moments is not None:
            work += float(self.moments @ rotations.ravel())
        return -self.profile.value(state.time) * work


def _frame(stepper: Stepper, state: State, fields: tuple[str, ...],
           gravity: _Gravity | None) -> Frame:
    """Reconstruct only what is stored, in world axes; energies when ``gravity`` is given."""
    forcing: Forcing = stepper.forcing
    positions, velocities = stepper.positions_and_velocities(
        state, with_velocity="velocity" in fields)
    with_rotation = "rotation" in fields or (gravity is not None and gravity.moments is not None)
    rotations = stepper.rotations(state) if with_rotation else None
    if forcing.motion is not None:
        from rodsim.scene.supports import world_rotation_vectors

        motion = forcing.motion.state(state.time)
        if velocities is not None:
            velocities = motion.velocity_to_world(positions, velocities)
        positions = motion.to_world(positions)
        if rotations is not None:
            rotations = world_rotation_vectors(motion, rotations)
    arrays = {"position": positions}
    if "rotation" in fields:
        arrays["rotation"] = rotations
    if "velocity" in fields:
        arrays["velocity"] = velocities
    energy = {}
    if gravity is not None:
        energy = {"kinetic": stepper.kinetic_energy(state),
                  "strain": stepper.strain_energy(state),
                  "gravity": gravity.potential(state, positions, rotations),
                  "work": state.work}
    return Frame(time=state.time, arrays=arrays, energy=energy)


def _worst_node(stepper: Stepper, state: State) -> tuple[int, str]:
    with np.errstate(all="ignore"):
        displacement = np.linalg.norm(stepper.positions(state) - stepper.rest, axis=1)
    bad = ~np.isfinite(displacement)
    if bad.any():
        return int(np.flatnonzero(bad)[0]), "is not finite"
    node = int(np.argmax(displacement))
    return node, f"moved {displacement[node]:.3g} m"


@with_one_blas_thread
def simulate(stepper: Stepper, state: State, *, steps: int, every: int = 1,
             fields: tuple[str, ...] = ("position", "rotation"), energy: bool = True,
             sink: Callable[[Frame], None] | None = None, energy_factor: float = 1e6,
             progress_description: str | None = None, resume_from: Checkpoint | None = None,
             on_checkpoint: Callable[[Checkpoint], None] | None = None,
             checkpoint_interval_s: float = 2.0,
             stop_requested: Callable[[], bool] | None = None) -> RunResult:
    """Run ``steps`` steps from ``state``, handing frame 0 and every ``every``-th step to
    ``sink``. Raises ``SimulationError`` (naming the step, time and worst node) when the
    state stops being finite or the energy exceeds ``energy_factor`` times its scale;
    frames handed over before that stay handed over.

    Checkpoints: ``on_checkpoint`` gets a ``Checkpoint`` about every
    ``checkpoint_interval_s`` seconds of wall time, each after the frame of its step was
    handed over. ``stop_requested()`` is asked after every step; when it says True the run
    hands over a last checkpoint and returns with ``interrupted`` set. ``resume_from``
    continues from a checkpoint (its state replaces ``state``; its frames were handed over
    before): the steps, frames and checks that follow are those of the uninterrupted run,
    bit for bit. BLAS runs on one thread meanwhile (``rodsim.blas_threads``)."""
    from rodsim.progress import progress

    sink = sink or (lambda frame: None)
    with np.errstate(over="ignore"):  # absurd loads overflow here; the checks report them
        scale = stepper.energy_scale(steps * stepper.dt)
    if resume_from is not None:
        state, first_step = resume_from.state, resume_from.step + 1
        start_energy, prior_wall = resume_from.start_energy, resume_from.wall_time_s
        prior_cpu = resume_from.cpu_time_s
    else:
        first_step, prior_wall, prior_cpu = 1, 0.0, 0.0
        start_energy = stepper.kinetic_energy(state) + stepper.strain_energy(state)
    sink_time = 0.0  # the sink's (and checkpoints') share of the loop's wall time
    frame_count = 0
    gravity = _Gravity(stepper) if energy else None
    if plan := getattr(stepper, "plan_output", None):  # what the frames will need
        plan(every=every, rotations="rotation" in fields, energy=energy)
    # Load or compile the numba kernels before the clock starts (the first call of each):
    # a step's frame, and the start's, which no step reconstructed (a kernel of its own).
    _frame(stepper, stepper.step(state), fields, gravity)
    _frame(stepper, state, fields, gravity)
    stepper.iteration_count = resume_from.iteration_count if resume_from else 0
    stepper.unconverged_steps = resume_from.unconverged_steps if resume_from else 0
    if reset := getattr(stepper, "reset_statistics", None):  # its own counters, if any
        reset()
    if plan := getattr(stepper, "plan_steps", None):  # no steps computed ahead past the end
        plan(steps - first_step + 1)
    bar = progress(steps, progress_description or stepper.method)
    if first_step > 1:
        bar.update(first_step - 1)
    watching = on_checkpoint is not None or stop_requested is not None
    started, started_cpu = clock.perf_counter(), clock.thread_time()
    next_checkpoint = started + checkpoint_interval_s

    def store(current: State) -> None:
        nonlocal sink_time, frame_count
        frame = _frame(stepper, current, fields, gravity)
        before = clock.perf_counter()
        sink(frame)
        sink_time += clock.perf_counter() - before
        frame_count += 1

    def checkpoint(current: State, step: int) -> None:
        nonlocal sink_time, next_checkpoint
        before = clock.perf_counter()
        if on_checkpoint is not None:
            on_checkpoint(Checkpoint(
                step=step, state=current, start_energy=start_energy,
                unconverged_steps=stepper.unconverged_steps,
                iteration_count=stepper.iteration_count,
                wall_time_s=prior_wall + before - started - sink_time,
                cpu_time_s=prior_cpu + clock.thread_time() - started_cpu - sink_time))
        after = clock.perf_counter()
        sink_time += after - before
        next_checkpoint = after + checkpoint_interval_s

    def fail(current: State, step: int, reason: str) -> None:
        node, how = _worst_node(stepper, current)
        bar.close()
        raise SimulationError(f"{reason} at step {step} (t = {current.time:.6g} s); worst node "
                              f"{node} {how}. Lower dt, the loads or use method modal_warping")

    if resume_from is None:
        store(state)
    check_every = 16
    interrupted = False
    # Overflow is reported by the checks below, as a SimulationError, not as warnings.
    errstate = np.errstate(over="ignore", invalid="ignore")
    errstate.__enter__()
    try:
        for step in range(first_step, steps + 1):
            state = stepper.step(state)
            # NaN or inf anywhere in q or q' makes the product so (half the cost of two sums)
            if not math.isfinite(float(state.q @ state.q_dot)):
                fail(state, step, "the state became NaN or infinite")
            if step % check_every == 0 or step == steps:
                mechanical = stepper.kinetic_energy(state) + stepper.strain_energy(state)
                limit = energy_factor * (start_energy + scale(state.time) + 1e-300)
                if not math.isfinite(mechanical):
                    fail(state, step, "the energy overflowed")
                if mechanical > limit:
                    fail(state, step, f"the energy ran away ({mechanical:.3g} J, more than "
                                      f"{energy_factor:.3g} times its scale)")
                before = clock.perf_counter()
                bar.update(check_every if step % check_every == 0 else step % check_every)
                sink_time += clock.perf_counter() - before
            if step % every == 0:
                store(state)
            if watching and step < steps:
                if stop_requested is not None and stop_requested():
                    checkpoint(state, step)
                    interrupted = True
                    break
                if on_checkpoint is not None and clock.perf_counter() >= next_checkpoint:
                    checkpoint(state, step)
    finally:
        errstate.__exit__(None, None, None)
        bar.close()
    wall = prior_wall + clock.perf_counter() - started - sink_time
    # The sink's share is taken off the CPU time by its wall time: a thread CPU clock
    # reading costs ~0.7 us here (a system call), two a frame were 4% of the paper rod's
    # step. It reads low only by any time the sink waited for a core.
    cpu = prior_cpu + clock.thread_time() - started_cpu - sink_time
    done = step if interrupted else steps
    iterations = stepper.iteration_count / done if done else 0.0
    return RunResult(steps=done, frame_count=frame_count, wall_time_s=wall, state=state,
                     unconverged_steps=stepper.unconverged_steps,
                     iterations_per_step=iterations, interrupted=interrupted,
                     cpu_time_s=cpu)


