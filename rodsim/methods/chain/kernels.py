"""Which kernels a ``modal_chain`` run steps with: numba's compiled ones, or their
interpreted twins (``rodsim.methods.compiled.interpreted``: the same code and arithmetic,
so the same result bit for bit, ~1,000 times slower).

``choose_kernels``: "numba" when numba's cache holds the compiled kernels; without numba,
"python". When they are not compiled yet (a new machine, checkout or version), compiling
them costs ``compiling.USUAL_COMPILE_S`` (~45 s on 2 cores): a run that would take less
interpreted (``interpreted_seconds``; the paper rod's 300 steps: ~9 s) steps interpreted
while a background process (``python -m rodsim.methods.chain.warm``) compiles them for the
next run; a longer run compiles them first. Either way a line on stderr says so.
"""

from __future__ import annotations

import sys

from rodsim.methods import compiled, compiling
from rodsim.methods.chain import kinematics, mechanics, newton

METHOD = "modal_chain"
# Interpreted cost, measured on the paper rod (31 links, 9 coordinates, 300 steps: 31 ms a
# step, 3.6 residuals): s per step per link and coordinate (+3 for the link's own terms),
# and of the set-up per link and joint coordinate (3 per link).
_STEP_S = 8.5e-5
_SETUP_S = 2e-5


def entry_points() -> tuple:
    """The kernels a run calls from Python (each compiled, and cached, on its own)."""
    return (newton.chain_steps, newton.frame_outputs, kinematics.pose, kinematics.motion,
            mechanics.generalized, mechanics.jacobian, mechanics.mass_rows,
            mechanics.mass_matrix, mechanics.consistent_mass, mechanics.world_loads)


def interpreted_seconds(edge_count: int, mode_count: int, steps: int | None) -> float:
    """Estimated wall time of a run interpreted: ``steps`` steps (None: unknown, inf) of a
    chain of ``edge_count`` links and ``mode_count`` coordinates."""
    if steps is None:
        return float("inf")
    return (steps * edge_count * (mode_count + 3) * _STEP_S
            + 3 * edge_count * edge_count * _SETUP_S)


def choose_kernels(chain, mode_count: int, steps: int | None) -> str:
    """"numba" or "python" for a run of ``steps`` steps (see the module docstring)."""
    if not compiled.HAVE_NUMBA:
        return "python"
    if compiled.cached(entry_points()):
        return "numba"
    usual = compiling.USUAL_COMPILE_S[METHOD]
    guess = interpreted_seconds(chain.edge_count, mode_count, steps)
    if guess >= usual:
        compiling.announce(METHOD)  # the kernels compile at their first call
        return "numba"
    pid = compiling.compile_in_background(METHOD, "rodsim.methods.chain.warm")
    where = (f"compiling them in the background for the next run (process {pid}, usually "
             f"about {usual} s)" if pid else "another process is compiling them")
    print(f"rodsim: {METHOD}'s compiled kernels are not in numba's cache "
          f"({compiling.cache_folder()}); {where}; this run steps interpreted, the same "
          f"arithmetic (about {guess:.0f} s)", file=sys.stderr, flush=True)
    return "python"


def kernel_modules(kernels: str) -> tuple:
    """(kinematics, mechanics, newton): the modules, or their kernels' interpreted twins."""
    modules = (kinematics, mechanics, newton)
    if kernels == "numba":
        return modules
    if kernels != "python":
        raise ValueError(f"{METHOD}: kernels must be 'numba' or 'python', got {kernels!r}")
    return tuple(compiled.Interpreted(module) for module in modules)
