"""Static equilibrium of the geometrically exact model by load stepping with Newton.

The loads (at their full values, or at the profiles' values at ``time``) are applied as
lambda times their value, lambda from 0 to 1 in increments of 1 / ``increments`` at most.
The first is halved until the linear solution under it moves no node by more than
``FIRST_REACH`` of the structure's diagonal (one factorization of the rest tangent: soft
structures, whose Newton from rest fails at larger increments after 10 to 30 updates).
Each increment starts from the last equilibrium moved on by the secant of the last
increment and is solved by Newton (``system.newton``) on the positions and, by
multiplicative spatial increments R <- exp([dphi]) R, the rotations. An increment that
does not converge is halved (one that could still be halved is given up after
``PATIENCE`` updates unless Newton is converging by then); one that converges easily
lets the next grow back (up to 1 / ``increments``). A moving support, given with
``time``, is carried to its pose at that time along with the loads (Q^lambda, lambda d).

Tangent: for conservative loads (no follower loads, no fixed-direction moments: gravity
and world forces are) the second derivative of the potential energy in the exponential
chart at the current state, element by element Dr + 1/2 [r_phi]x (``element``), which
is symmetric and, at a stable equilibrium, positive definite: CHOLMOD factorizes it.
Otherwise the exact, non-symmetric Dr, by GMRES or SuperLU.

Limit points. Load control cannot pass a limit point (the load the structure carries
peaks, the tangent turns singular) nor follow an unstable path past a bifurcation
without noticing: the path stops there and reports the load factor, which is a result
(a lattice or mesh buckling under its own weight), not an error. Detected when Newton
fails at every increment down to ``min_increment`` near lambda (limit point), or when
the converged tangent is no longer positive definite (CHOLMOD; conservative loads only):
the increment is then bisected to bracket the load factor where stability is lost to
``min_increment``. No arc-length continuation: the path is not followed beyond. A path
can also end where an element's end turns a quarter turn from its corotated frame
(``element.ANGLE_LIMIT``), far beyond small strain: the message then says so.

A part that nothing holds (free, or only partly fixed, so that it can move rigidly)
has no unique equilibrium; ``solve_static`` refuses it, naming a node of the part.

Measured (shared 2-core machine, 8 mm rubber meshes of 1.4 m under their own weight):
blub_fish (10,786 nodes, 32,352 rods) at 0.098 m/s^2 in 61 s (13.6 mm sag); at 9.8 m/s^2
its path reaches a limit point at load factor 0.0406-0.0422 (0.40 m/s^2, 0.18 m sag) in
162 s wall, 123 s CPU at load 1.9-2.7 (96 updates, 89 matrices, 0.42 s to form and
0.65-0.84 s to factorize each; before the first-increment and patience rules 112 and 106:
156 s wall, 132 s CPU run right after it; 314 s recorded earlier). cgal_dino (3,916
nodes, 11,742 rods) clamped by its feet, gravity along -z: at 9.8 m/s^2 a limit point at
0.0203-0.0219 in 43 s wall, 36 s CPU at load 2.5-2.8 (123 updates, 113 matrices; before
the two rules 219 and 204: 79 s wall, 68 s CPU run right after it; 78 against 96 s at
load 3-3.5); the same equilibria to 1e-14 m. Recorded earlier for cgal_dino, gravity
axis not noted: 0.1 m/s^2 in 23-33 s; at 9.8 m/s^2 fallen over by load factor 0.109
(2.6 m), an element end at pi/2, in 136-204 s (along -z, its up axis, the path stops at
the limit point above instead).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from rodsim.geometry.graph import RodGraph
from rodsim.methods.base import State
from rodsim.methods.nonlinear_full.element import RotationLimitError, chart_correction
from rodsim.methods.nonlinear_full.model import (
    NonlinearModel,
    Prescribed,
    Supports,
    rigid_motion_check,
)
from rodsim.methods.nonlinear_full.system import Linearization, SparseSolver, newton
from rodsim.rotations import exp_map, log_map
from rodsim.scene.loads import LoadSet

# The first increment is halved (from 1 / increments) until its linear solution moves no
# node by more than this fraction of its bounding box's diagonal. Measured under gravity
# (linear reach at full load: cgal_dino 22 m, diagonal 2.05 m; blub_fish 2.2 m, 1.79 m),
# Newton from rest converged at 3.4% and 3.0% (load factors 0.0031, 0.025) and failed at
# 6.8% and 6.1% (0.0063, 0.05) after 10 to 30 updates.
FIRST_REACH = 0.05
# Newton updates after which an increment that can still be halved is given up unless
# converging (``system.PROGRESS``): the converged increments of
# cgal_dino and blub_fish took 9-13 updates, and converge from their 10th.
PATIENCE = 10


@dataclass(frozen=True)
class StaticPath:
    """The equilibria found along the load path.

    Attributes:
        steps: ((lambda, state), ...) the converged increments, lambda ascending; each
            state a ``rodsim.methods.base.State`` at rest (``q`` displacements and rotation
            vectors, node-major (6N,); zero velocities).
        complete: whether lambda reached 1.
        limit_load_factor: where the path stopped, at a limit point, a loss of stability or
            an element's rotation limit (between the last converged lambda and this; the
            message says which), else None.
        message: what happened, one line.
        iterations: Newton updates in all.
        matrices: tangent matrices factorized in all (Newton's and the stability checks').
    """

    steps: tuple[tuple[float, State], ...]
    complete: bool
    limit_load_factor: float | None
    message: str
    iterations: int
    matrices: int = 0

    @property
    def final(self) -> State | None:
        """The state at the highest load factor reached (None if none converged)."""
        return self.steps[-1][1] if self.steps else None


class _StaticLinearization(Linearization):
    def __init__(self, evaluation, symmetric: bool) -> None:
        self.evaluation = evaluation
        self.residual = evaluation.free_residual()
        self.scale = evaluation.scale
        self.symmetric = symmetric

    def matrix(self) -> sp.csr_matrix:
        evaluation = self.evaluation
        blocks = evaluation.blocks
        model = evaluation.model
        element = blocks["config"]
        if self.symmetric:
            element = element + chart_correction(evaluation.element_residual)
            element = 0.5 * (element + np.swapaxes(element, 1, 2))
        node = None
        if blocks["follower"] is not None:
            node = np.zeros((model.node_count, 6, 6))
            node[model.loads.follower_nodes] = blocks["follower"]
        return model.scatter.matrix(element, node)


def _linear_reach(model: NonlinearModel, solver: SparseSolver, full, symmetric: bool
                  ) -> float:
    """The largest node displacement (m) of the linear solution at rest under the full
    loads (one factorization of the rest tangent); 0 where it cannot be had."""
    evaluation = model.evaluate(model.rest, np.repeat(np.eye(3)[None], model.node_count,
                                                      axis=0), full)
    linearization = _StaticLinearization(evaluation, symmetric)
    solver.factorize(linearization.matrix(), symmetric=symmetric)
    update = np.zeros(6 * model.node_count)
    update[model.free] = solver.solve(-linearization.residual)
    reach = float(np.linalg.norm(update.reshape(-1, 6)[:, :3], axis=1).max())
    return reach if np.isfinite(reach) else 0.0


def _interpolated(supports: Supports, target: Prescribed, factor: float) -> Prescribed:
    """The support pose lambda of the way from rest to ``target`` (Q^lambda, lambda d)."""
    position = supports.rest + factor * (target.position - supports.rest)
    return Prescribed(position, exp_map(factor * log_map(target.rotation)),
                      target.velocity, target.acceleration)


def solve_static(graph: RodGraph, *, loads: LoadSet, fixed_dof: np.ndarray,
                 time: float | None = None, motion=None, increments: int = 10,
                 tolerance: float = 1e-10, iterations: int = 30,
                 min_increment: float = 1e-3,
                 progress: Callable[[float], None] | None = None) -> StaticPath:
    """The equilibrium path of ``graph`` under ``loads`` (see the module docstring).

    Args:
        graph: the rod graph; loads: its loads (``rodsim.scene.loads.build_loads``).
        fixed_dof: (N, 6) bool fixed DOFs.
        time: s; take the loads' profiles (and ``motion``'s pose) at this time. None:
            every load at its full value, supports at rest.
        motion: the support motion (as for ``NonlinearFullStepper``), used with ``time``.
        increments: the first increments of lambda are 1 / increments.
        tolerance: relative residual of Newton's convergence; iterations: per increment.
        min_increment: the smallest increment tried (and the limit point's bracket).
        progress: called with each converged load factor.

    Raises:
        InputError: a part of the graph can move rigidly.
    """
    model = NonlinearModel(graph, loads=loads, fixed_dof=fixed_dof)
    rigid_motion_check(model)
    supports = Supports(model.rest, model.fixed, motion if time is not None else None)
    target = supports.at(time if time is not None else 0.0)
    full = model.loads.factors(time) if time is not None else model.loads.full()
    symmetric = model.loads.conservative
    solver = SparseSolver(model.scatter)
    free = model.free

    def solve(start, factor, origin, patience=0):
        """Newton at load factor ``factor`` from ``start`` (``system.newton``'s
        ``patience``); ``origin``: the last equilibrium."""
        prescribed = _interpolated(supports, target, factor)
        factors = full.scaled(factor)
        start = supports.impose(prescribed, *start)

        def evaluate(point):
            return _StaticLinearization(model.evaluate(point[0], point[1], factors),
                                        symmetric)

        def move(point, update, step):
            full_update = np.zeros(6 * model.node_count)
            full_update[free] = step * update
            full_update = full_update.reshape(-1, 6)
            return point[0] + full_update[:, :3], exp_map(full_update[:, 3:]) @ point[1]

        def increment(point) -> float:  # from the last equilibrium
            spin = log_map(point[1] @ np.swapaxes(origin[1], 1, 2))
            step = np.concatenate([point[0] - origin[0], spin], axis=1).reshape(-1)
            return float(np.linalg.norm(model.update_weights * step[free]))

        outcome = newton(evaluate, start, move=move, solver=solver, weights=model.weights,
                         update_weights=model.update_weights, increment=increment,
                         rounding=model.rounding,
                         tolerance=tolerance, iterations=iterations, patience=patience)
        stable = None
        if outcome.converged and symmetric and solver.use_cholmod:
            # Newton's last factorization may be older than the equilibrium (or absent: the
            # predictor can be exact): factorize its tangent to see whether it is stable.
            solver.factorize(evaluate(outcome.point).matrix(), symmetric=True)
            stable = solver.positive_definite
        return outcome, stable

    def state(point) -> State:
        q = np.concatenate([point[0] - model.rest, log_map(point[1])], axis=1).ravel()
        return State(time=0.0 if time is None else float(time), q=q,
                     q_dot=np.zeros_like(q))

    def secant(point, previous, scale):
        """The point moved on by ``scale`` times the step from ``previous`` to it."""
        if previous is None or scale == 0.0:
            return point
        spin = log_map(point[1] @ np.swapaxes(previous[1], 1, 2))
        return (point[0] + scale * (point[0] - previous[0]),
                exp_map(scale * spin) @ point[1])

    point = (model.rest.copy(), np.repeat(np.eye(3)[None], model.node_count, axis=0))
    previous, last_step = None, 0.0
    factor, step_size, first = 0.0, 1.0 / increments, 1.0 / increments
    if not supports.moving:  # the loads alone move it: r(rest) is lambda r_1
        reach = _linear_reach(model, solver, full, symmetric)
        size = float(np.linalg.norm(np.ptp(model.rest, axis=0)))
        while reach * step_size > FIRST_REACH * size and 0.5 * step_size >= min_increment:
            step_size *= 0.5  # the halvings Newton would fail through otherwise
    steps: list[tuple[float, State]] = []
    total = 0
    limit, message = None, ""
    while factor < 1.0:
        trial = factor + step_size
        if trial > 1.0 - 1e-12:  # not a sliver of an increment left by rounding
            trial = 1.0
        # An increment that can still be halved is given up after PATIENCE updates unless
        # Newton is converging by then: halving it is cheaper than wandering on (the
        # increments beyond the dino's limit point took all 30 updates to fail).
        outcome, stable = solve(secant(point, previous, (trial - factor) / last_step
                                       if last_step else 0.0), trial, point,
                                0 if 0.5 * step_size < min_increment else PATIENCE)
        total += outcome.iterations
        if outcome.converged and stable is False:
            low, high = factor, trial
            while high - low > min_increment:  # bisect for where stability is lost
                middle = 0.5 * (low + high)
                probe, probe_stable = solve(point, middle, point)
                total += probe.iterations
                if probe.converged and probe_stable is not False:
                    low = middle
                    previous, point = point, probe.point
                    steps.append((middle, state(point)))
                else:
                    high = middle
            limit = high
            message = (f"the tangent stops being positive definite at load factor "
                       f"{low:.6g} to {high:.6g}: a limit point or bifurcation (buckling)")
            break
        if outcome.converged:
            previous, point = point, outcome.point
            last_step = trial - factor
            factor = trial
            steps.append((factor, state(point)))
            if progress is not None:
                progress(factor)
            if outcome.iterations <= 4:
                step_size = min(first, 2.0 * step_size)
            continue
        step_size *= 0.5
        if step_size < min_increment:
            limit = factor + 2.0 * step_size
            if isinstance(outcome.error, RotationLimitError):
                message = (f"the path stops at load factor {factor:.6g}: beyond it {outcome.reason}"
                           " (far past small strain; not a limit point of the model)")
            else:
                message = (f"Newton fails at every increment down to {2 * step_size:.3g} "
                           f"beyond load factor {factor:.6g} ({outcome.reason}): a limit point")
            break
    complete = factor >= 1.0 and limit is None
    if complete:
        message = f"equilibrium at full load in {len(steps)} increments, {total} updates"
    return StaticPath(steps=tuple(steps), complete=complete, limit_load_factor=limit,
                      message=message, iterations=total, matrices=solver.factorizations)
