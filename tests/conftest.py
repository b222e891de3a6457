"""Shared by the suite.

The suite starts no detached compile (``RODSIM_BACKGROUND_COMPILE=0``): a test that wants
one (``test_first_run.py``) sets the variable for its own processes. ``ahead_cache``: a
numba cache folder holding only modal_chain's ahead-of-time module.
"""

import os
import re
import shutil

import pytest

os.environ["RODSIM_BACKGROUND_COMPILE"] = "0"
# What a missing C compiler or Python headers make pycc fail with.
_TOOLCHAIN = re.compile(r"CompileError|LinkError|Python\.h|command '.*' failed|No such file or "
                        r"directory: '.*(cc|gcc)'", re.IGNORECASE)


@pytest.fixture(scope="session")
def ahead_cache(tmp_path_factory):
    """A cache folder holding the ahead-of-time module (``rodsim.methods.ahead``), built
    from this process's compiled kernels as ``python -m rodsim.methods.chain.warm`` does
    (~25 s)."""
    from rodsim.methods import compiled
    from rodsim.methods.chain import kernels, warm

    if not compiled.HAVE_NUMBA:
        pytest.skip("numba not installed: nothing is compiled ahead")
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: numba.pycc cannot build (runs then load numba's cache)")
    warm.warm()  # every entry point compiled (numba's cache is read before the switch)
    folder = tmp_path_factory.mktemp("ahead_cache")
    before = os.environ.get("NUMBA_CACHE_DIR")
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    try:
        built = kernels.build_ahead()
        failure = "" if built else next(folder.rglob("*.failed")).read_text()
    finally:
        if before is None:
            del os.environ["NUMBA_CACHE_DIR"]
        else:
            os.environ["NUMBA_CACHE_DIR"] = before
    if not built and _TOOLCHAIN.search(failure):  # the machine's, not rodsim's
        pytest.skip(f"no C toolchain for numba.pycc here: {failure.strip()[:200]}")
    assert built, failure
    return folder
