"""Shared by the suite.

The suite starts no detached compile (``RODSIM_BACKGROUND_COMPILE=0``): a test that wants
one (``test_first_run.py``) sets the variable for its own processes. ``ahead_cache``: a
numba cache folder holding only modal_chain's ahead-of-time module.
"""

import os
import shutil

import pytest

os.environ["RODSIM_BACKGROUND_COMPILE"] = "0"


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
        assert kernels.build_ahead() is not None
    finally:
        if before is None:
            del os.environ["NUMBA_CACHE_DIR"]
        else:
            os.environ["NUMBA_CACHE_DIR"] = before
    return folder
