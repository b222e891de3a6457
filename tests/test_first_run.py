"""A first run on a new machine (issue 18): an empty numba cache is said, not sat through.

Each case runs ``rodsim run`` as a real process with a fresh ``NUMBA_CACHE_DIR`` under
``tmp_path`` (what CI and a new checkout have) and stops it, and any compile it started,
as soon as what it says is checked, so no case waits for a compile.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
from test_robustness_common import make_rod

from rodsim.methods import compiled

pytestmark = pytest.mark.skipif(not compiled.HAVE_NUMBA, reason="nothing compiles without numba")
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rod(tmp_path_factory):
    return make_rod(tmp_path_factory.mktemp("rod"))


def _start(rod, tmp_path, steps: int) -> subprocess.Popen:
    scenario = tmp_path / "chain.yaml"
    scenario.write_text("loads: {gravity: [0, -9.8, 0]}\n"
                        f"time: {{dt: 0.0333333333333333, steps: {steps}}}\n"
                        "method: modal_chain\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), RODSIM_BACKGROUND_COMPILE="1")
    return subprocess.Popen(
        [sys.executable, "-m", "rodsim", "run", str(scenario), "--graph", str(rod[0]),
         "--modes", str(rod[1]), "-o", str(tmp_path / "out.h5")], cwd=ROOT, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _first_line(process: subprocess.Popen, timeout: float = 120.0) -> str:
    """The first stderr line that starts with 'rodsim:'."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if line.startswith("rodsim:"):
            return line.strip()
        if not line and process.poll() is not None:
            break
    raise AssertionError("no compile line on stderr")


def test_a_long_run_on_an_empty_cache_says_it_compiles(rod, tmp_path):
    """A run long enough to be worth compiling for names the method and the usual compile
    time in one line before compiling (then the test stops it)."""
    process = _start(rod, tmp_path, steps=100_000)
    try:
        line = _first_line(process)
    finally:
        process.kill()
        process.communicate()
    assert re.search(r"compiling modal_chain's kernels .*usually about \d+ s", line), line
    assert str(tmp_path / "cache") in line  # where the cache lives


def test_a_short_run_on_an_empty_cache_steps_interpreted_and_compiles_behind(rod, tmp_path):
    """A short run steps with the interpreted kernels at once (the same arithmetic), says
    so and which process compiles them for the next run, and records its kernels."""
    process = _start(rod, tmp_path, steps=5)
    line = _first_line(process)
    found = re.search(r"\(process (\d+),", line)
    assert found and "this run steps interpreted" in line, line
    try:
        os.killpg(int(found.group(1)), signal.SIGTERM)  # the background compile
    except ProcessLookupError:
        pass
    out, err = process.communicate(timeout=120)
    assert process.returncode == 0, err
    with h5py.File(tmp_path / "out.h5", "r") as h5:
        assert h5.attrs["kernels"] == "python" and h5["node/position"].shape[0] == 6
