"""The lowest vibration modes of a rod graph, mass-normalized: ``compute_modes``.

It makes the ``rodsim.modal.basis.ModalBasis`` that ``rodsim modes`` caches and
``rodsim run`` integrates with: assembly, constraints, rigid-motion count, eigen-solve
(a per-component basis, ``modes.per_component``, in ``rodsim.modal.components``).

Zero modes. The constraints leave ``expected_rigid_count`` rigid motions (6 per free
connected component, fewer where fixed DOFs restrict them); they are found at lambda ~ 0
and kept or dropped (``modes.rigid``). More zero modes than that are a mechanism and
are reported (a connected frame structure has none; numerically, an extremely
ill-conditioned one can show them). Scales: lambda_scale = max over free DOFs of
K_ii / M_ii (about the highest eigenvalue). Rounding leaves K's rigid null space at
~1e-15 lambda_scale, so |lambda| <= 1e-13 lambda_scale counts as zero. A structure
without rigid motions is solved with shift 0 (K itself is factorized); one with rigid
motions with shift -1e-12 lambda_scale, which keeps K - sigma M positive definite.

Spectra past double precision. lambda_scale / lambda_1 grows as (L / h)^4 along a rod
(3e17 for the paper rod at 10,000 nodes, elements 20 um against its 4 mm section): then
lambda_1 itself lies below the assembled K's rounding and the 1e-13 lambda_scale
threshold. ``lowest_eigenpairs`` refines such solves with the stiffness's square root
(``rodsim.fem.assembly.strain_operator``) and rescales the zero threshold to its
rounding; a model it cannot refine (free parts, whose shift is far above lambda_1, or a
spread past ~1e21) is refused with an ``InputError`` naming the element length to use.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from rodsim.config.structure import ModesConfig
from rodsim.errors import InputError, SimulationError
from rodsim.geometry.graph import RodGraph
from rodsim.modal.basis import (
    SHIFT_FRACTION,
    ZERO_FRACTION,
    ModalBasis,
    ModesReport,
    check_nodes_have_rods,
    expected_rigid_count,
)

# Bump when a change to the element, assembly or solver changes the modes computed from
# the same inputs, so that cached modes files are recomputed.
ALGORITHM_VERSION = 2  # 2: refinement with K = G^T G of spectra past double precision


def modes_inputs(graph: RodGraph, modes_config: ModesConfig) -> dict:
    """Everything the modes of ``graph`` depend on, as JSON-able data (the cache key)."""
    from rodsim.modal.eigen import resolve_backend

    material = graph.material
    return {
        "graph_digest": graph.digest(),
        "section": {"shape": graph.section.shape, **dict(sorted(graph.section.dimensions.items()))},
        "material": {"density": material.density, "youngs_modulus": material.youngs_modulus,
                     "shear_modulus": material.shear_modulus},
        "constraints": [[c.node_set, c.fix] for c in graph.constraints],
        "modes": {"count": modes_config.count, "rigid": modes_config.rigid,
                  "solver": modes_config.solver,
                  # recorded only when set, so that existing caches stay valid
                  **({"per_component": True} if modes_config.per_component else {})},
        "solver": {"backend": resolve_backend(modes_config.solver),
                   "shift_fraction": SHIFT_FRACTION, "zero_fraction": ZERO_FRACTION,
                   "algorithm_version": ALGORITHM_VERSION},
    }


def compute_modes(graph: RodGraph, modes_config: ModesConfig, *,
                  progress: Callable[[str, int], None] | None = None,
                  source: str = "structure") -> tuple[ModalBasis, ModesReport]:
    """The ``modes_config.count`` lowest modes of ``graph`` under its constraints.

    Args:
        graph: the rod graph (sections, material, constraints included).
        modes_config: count, rigid keep | drop, solver auto | cholmod | scipy.
        progress: called as progress(stage, done) with stage "assemble", "factorize"
            or "solve" (done: operator applications so far).
        source: the structure file's name, for messages about its keys.

    Returns:
        The modal basis and a report (times, residuals, zero-mode analysis, warnings);
        with ``modes_config.per_component`` a ``rodsim.modal.components.
        ComponentModalBasis`` (every component's own lowest modes).
    """
    if modes_config.per_component:
        from rodsim.modal.components import compute_component_modes

        return compute_component_modes(graph, modes_config, progress=progress)
    from rodsim.fem.assembly import assemble, fixed_dof_mask, strain_operator
    from rodsim.modal.eigen import NotPositiveDefinite, lowest_eigenpairs
    from rodsim.modal.refine import PrecisionLimit

    def tell(stage: str, done: int = 0) -> None:
        if progress is not None:
            progress(stage, done)

    check_nodes_have_rods(graph)
    start = time.perf_counter()
    fixed = fixed_dof_mask(graph)
    free = np.flatnonzero(~fixed.reshape(-1))
    if free.size == 0:
        raise InputError(f"{source}: constraints: every DOF is fixed, so there is nothing to "
                         "vibrate; fix fewer nodes")
    if modes_config.count > free.size:  # before any work: the basis could not have them
        raise InputError(f"{source}: modes.count: {modes_config.count} modes asked for, but "
                         f"the constraints leave {free.size} free DOFs; ask for at most "
                         f"{free.size}")
    tell("assemble")
    stiffness, mass = assemble(graph)
    stiffness_free = stiffness[free][:, free]
    mass_free = mass[free][:, free]
    rigid_count = expected_rigid_count(graph, fixed)
    assembly_s = time.perf_counter() - start

    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        scale = float(np.max(stiffness_free.diagonal() / mass_free.diagonal()))
    if not math.isfinite(scale):
        raise InputError(f"{source}: material: the stiffness-to-mass ratio of some DOF is "
                         f"{scale:g} 1/s^2 (density, moduli or section far out of range); "
                         "check their units")
    zero_tolerance = ZERO_FRACTION * scale
    extra = rigid_count if modes_config.rigid == "drop" else 0
    request = min(modes_config.count + extra, free.size)
    tell("factorize")
    solves = 0

    def on_solve() -> None:
        nonlocal solves
        solves += 1
        tell("solve", solves)

    shift = -SHIFT_FRACTION * scale if rigid_count else 0.0
    for _attempt in range(4):
        try:
            # overflow is reported below, as one line, instead of as numpy warnings
            with np.errstate(over="ignore", invalid="ignore"):
                result = lowest_eigenpairs(
                    stiffness_free, mass_free, request, shift=shift,
                    zero_tolerance=zero_tolerance, backend=modes_config.solver,
                    on_solve=on_solve, strain=lambda: strain_operator(graph).tocsc()[:, free],
                    rigid_count=rigid_count)
            break
        except PrecisionLimit as error:
            raise InputError(_precision_message(graph, source, error, rigid_count)) from None
        except NotPositiveDefinite:
            # A mechanism, or rounding made K's null space slightly indefinite: shift more.
            shift = 100.0 * shift if shift else -SHIFT_FRACTION * scale
        except ArithmeticError as error:
            raise SimulationError(f"eigen-solve failed: {error}") from None
    else:
        raise SimulationError("K - sigma M is not positive definite even with sigma = "
                              f"{shift:.3g}; the stiffness matrix is indefinite")

    values, vectors = result.eigenvalue, result.vector
    zero_tolerance = result.zero_tolerance  # rescaled where the solve was refined
    if not (np.isfinite(values).all() and np.isfinite(result.residual).all()):
        raise InputError(f"{source}: material: the eigen-solve overflowed (eigenvalues up to "
                         f"{np.nanmax(np.abs(values)):.3g} 1/s^2); the moduli, density or "
                         "section are far out of floating-point range; check their units")
    is_zero = np.abs(values) <= zero_tolerance
    zero_count = int(is_zero.sum())
    mechanisms = max(0, zero_count - rigid_count)
    warnings = []
    if mechanisms:
        warnings.append(f"{zero_count} zero-frequency modes but only {rigid_count} rigid-body "
                        f"motions: {mechanisms} mechanism mode(s) move parts without "
                        "deforming them; check the connectivity and constraints")
    if zero_count < min(rigid_count, request):
        warnings.append(f"expected {rigid_count} rigid-body modes, found {zero_count} below "
                        f"{zero_tolerance:.3g} 1/s^2: the rigid modes are not resolved")
    keep = np.arange(values.size)
    dropped = 0
    if modes_config.rigid == "drop":
        keep = np.flatnonzero(~is_zero)[:modes_config.count]
        dropped = zero_count
        if keep.size < modes_config.count:
            warnings.append(f"only {keep.size} elastic modes of the {modes_config.count} asked "
                            "for were found after dropping the zero modes")
    shape = np.zeros((keep.size, 6 * graph.node_count))
    shape[:, free] = vectors[:, keep].T
    basis = ModalBasis(
        eigenvalue=values[keep].copy(),
        shape=shape.reshape(keep.size, graph.node_count, 6),
        fixed_dof=fixed,
        residual=result.residual[keep].copy(),
        graph_digest=graph.digest(),
        rigid_mode_count=int(is_zero[keep].sum()),
    )
    report = ModesReport(
        dof_count=6 * graph.node_count, free_dof_count=int(free.size),
        matrix_nonzeros=int(stiffness_free.nnz), factor_nonzeros=result.factor_nonzeros,
        backend=result.backend, shift=result.shift, assembly_s=assembly_s,
        factorization_s=result.factorization_s, solve_s=result.solve_s,
        operator_applications=result.operator_applications, residual=basis.residual,
        expected_rigid_count=rigid_count, zero_mode_count=zero_count,
        mechanism_count=mechanisms, dropped_count=dropped, warnings=tuple(warnings))
    return basis, report


def _precision_message(graph: RodGraph, source: str, error: ArithmeticError,
                       rigid_count: int) -> str:
    """One line: the model's spectrum is too wide to solve, and how to narrow it. Bending
    spreads it as (L / h)^4, so elements (spread / limit)^(1/4) times longer fit."""
    from rodsim.modal.refine import EPS, REFINE_SPREAD

    spread = getattr(error, "spread", math.inf)
    shortest = float(graph.edge_length.min())
    size = max(graph.section.dimensions.values())
    # refinement resolves spreads up to ~1e21 (without rigid modes); plain Lanczos 1e12
    limit = REFINE_SPREAD / EPS if rigid_count else 1e21
    longer = shortest * (spread / limit) ** 0.25 if math.isfinite(spread) else math.nan
    fix = (f"fix a node of every free part, or use fewer nodes (elements of at least "
           f"{longer:.2g} m)" if rigid_count else
           f"use fewer nodes (elements of at least {longer:.2g} m)")
    return (f"{source}: the modes cannot be solved in double precision: the spectrum spans "
            f"{spread:.2g} (lambda_max / lambda_1; elements down to {shortest:.2g} m against a "
            f"{size:.2g} m section) and {error}; {fix}")
