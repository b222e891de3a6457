"""Which kernels a ``modal_chain`` run steps with: the ahead-of-time module, numba's
compiled ones, or their interpreted twins (``rodsim.methods.compiled.interpreted``: the
same code and arithmetic, so the same result bit for bit, ~1,000 times slower).

``choose_kernels``, in this order of preference:

- "ahead": the entry points compiled ahead of time into one extension module
  (``rodsim.methods.ahead``, in numba's cache folder) for the current sources: it loads
  in a millisecond without numba, where numba's cache costs ~0.9 s of a run's start
  (numba's import and its compiler's set-up). The kernel modules are not imported.
- "numba": numba's cache holds the compiled kernels. When the ahead-of-time module is
  missing, a background process (``python -m rodsim.methods.chain.warm``) builds it for
  the next run (``AHEAD_BUILD_S``), and a line on stderr says so; a build that failed (no
  C compiler) is recorded and not tried again. ``RODSIM_BACKGROUND_COMPILE=0`` starts no
  background process (``compiling.background_allowed``): such a run compiles first.
- "python", without numba; or when nothing is compiled yet (a new machine, checkout or
  version): compiling costs ``compiling.USUAL_COMPILE_S`` (~45 s on 2 cores), so a run
  that would take less interpreted (``interpreted_seconds``; the paper rod's 300 steps:
  ~9 s) steps interpreted while the background process compiles the kernels and builds
  the module; a longer run compiles first ("numba"). Either way a line on stderr says so.
"""

from __future__ import annotations

import sys
from pathlib import Path

from rodsim.methods import ahead, compiled, compiling

METHOD = "modal_chain"
AHEAD_NAME = "chain"  # the ahead-of-time module's name (``ahead.load``)
KERNEL_FILE = str(Path(__file__).with_name("newton.py"))  # a kernel module of the folder
MODULES = ("kinematics", "mechanics", "newton")
# Interpreted cost, measured on the paper rod (31 links, 9 coordinates, 300 steps: 31 ms a
# step, 3.6 residuals): s per step per link and coordinate (+3 for the link's own terms),
# and of the set-up per link and joint coordinate (3 per link).
_STEP_S = 8.5e-5
_SETUP_S = 2e-5


def _kernel_modules() -> tuple:
    from rodsim.methods.chain import kinematics, mechanics, newton

    return kinematics, mechanics, newton


def entry_points() -> tuple:
    """The kernels a run calls from Python (each compiled, and cached, on its own)."""
    kinematics, mechanics, newton = _kernel_modules()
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


AHEAD_BUILD_S = 25  # the ahead-of-time build on 2 cores, numba's kernels compiled (measured)


def _background(what: str, usual: int) -> str:
    """Start the background warm-up; the words that say so (``usual`` s it takes)."""
    pid = compiling.compile_in_background(METHOD, "rodsim.methods.chain.warm")
    return (f"{what} in the background for the next run (process {pid}, usually about "
            f"{usual} s)" if pid else "another process is compiling them")


def ahead_ready() -> bool:
    """Whether the ahead-of-time module for the current sources is built."""
    return ahead.load(AHEAD_NAME, KERNEL_FILE) is not None


def choose_kernels(chain, mode_count: int, steps: int | None) -> str:
    """"ahead", "numba" or "python" for a run of ``steps`` steps (see the module
    docstring)."""
    if ahead_ready():
        return "ahead"
    if not compiled.HAVE_NUMBA:
        return "python"
    background = compiling.background_allowed()
    if compiled.cached(entry_points()):
        if background and not ahead.failed(AHEAD_NAME, KERNEL_FILE):
            words = _background("building them", AHEAD_BUILD_S)
            print(f"rodsim: {METHOD}: building its kernels ahead of time "
                  f"({compiling.cache_folder()}): {words}; this run loads numba's cache",
                  file=sys.stderr, flush=True)
        return "numba"
    usual = compiling.USUAL_COMPILE_S[METHOD]
    guess = interpreted_seconds(chain.edge_count, mode_count, steps)
    if guess >= usual or not background:
        compiling.announce(METHOD)  # the kernels compile at their first call
        return "numba"
    words = _background("compiling them", usual + AHEAD_BUILD_S)  # then the module
    print(f"rodsim: {METHOD}'s compiled kernels are not in numba's cache "
          f"({compiling.cache_folder()}); {words}; this run steps interpreted, the same "
          f"arithmetic (about {guess:.0f} s)", file=sys.stderr, flush=True)
    return "python"


def kernel_modules(kernels: str) -> tuple:
    """(kinematics, mechanics, newton): the modules, the ahead-of-time module's entry
    points under the same names, or the kernels' interpreted twins."""
    if kernels == "ahead":
        built = ahead.load(AHEAD_NAME, KERNEL_FILE)
        if built is None:
            raise ValueError(f"{METHOD}: no ahead-of-time module for the current sources in "
                             f"{ahead.folder()}")
        return tuple(ahead.Namespace(built, name) for name in MODULES)
    modules = _kernel_modules()
    if kernels == "numba":
        return modules
    if kernels != "python":
        raise ValueError(f"{METHOD}: kernels must be 'ahead', 'numba' or 'python', got "
                         f"{kernels!r}")
    return tuple(compiled.Interpreted(module) for module in modules)


def build_ahead() -> Path | None:
    """Build the ahead-of-time module from the compiled entry points (each called once);
    returns its path, or None when it failed (recorded, so runs stop asking for it)."""
    try:
        return ahead.build(AHEAD_NAME, entry_points(), KERNEL_FILE)
    except Exception as error:  # no C compiler, a numba without pycc: numba's cache serves
        ahead.record_failure(AHEAD_NAME, KERNEL_FILE, error)
        return None
