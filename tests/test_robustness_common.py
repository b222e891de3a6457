"""Helpers of the robustness tests (no tests here): run the CLI in-process, check failures.

Every faulty input must end with exit code 2 and a single stderr line that names the input
(and, where the test knows it, the key path or element at fault); no traceback (an exception
escaping ``rodsim.cli.main`` fails the test), no output file, no temporary file left, and an
output that existed before byte for byte unchanged.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from pathlib import Path

from rodsim.cli import main

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Outcome:
    code: int
    out: str
    err: str


def cli(argv: list[str]) -> Outcome:
    """``rodsim ARGV`` in this process; stdout and stderr captured."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return Outcome(code, out.getvalue(), err.getvalue())


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file in ``folder`` (not recursive) with its bytes."""
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def assert_refused(outcome: Outcome, *, names: tuple[str, ...], folder: Path,
                   before: dict[str, bytes]) -> str:
    """Exit 2 with one line naming every string of ``names``; ``folder`` unchanged."""
    lines = outcome.err.strip().splitlines()
    assert outcome.code == 2, (outcome.code, outcome.err)
    assert len(lines) == 1, outcome.err
    assert "Traceback" not in outcome.err
    for name in names:
        assert name in lines[0], (name, lines[0])
    assert snapshot(folder) == before, "the command changed, added or left files"
    return lines[0]


ROD_YAML = """\
geometry: {line: {start: [0, 0, 0], end: [0.2, 0, 0], nodes: 12}}
section: {shape: circle, diameter: 0.004}
material: {density: 1100, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
constraints: [{nodes: [0], fix: all}]
modes: {count: 6}
"""


def make_rod(folder: Path) -> tuple[Path, Path]:
    """A clamped 12-node rubber rod: (graph, modes) files built by the real commands."""
    config = folder / "rod.yaml"
    config.write_text(ROD_YAML)
    graph, modes = folder / "rod.graph.h5", folder / "rod.modes.h5"
    assert cli(["build", "--config", config, "-o", graph]).code == 0
    assert cli(["modes", graph, "--config", config, "-o", modes]).code == 0
    return graph, modes


def stored(path: Path) -> tuple[dict, dict]:
    """(datasets by path, root attributes) of an HDF5 file, the checkpoint group left out."""
    import h5py

    arrays = {}
    with h5py.File(path, "r") as h5:
        def visit(name, item):
            if isinstance(item, h5py.Dataset) and not name.startswith("checkpoint"):
                arrays[name] = item[()]
        h5.visititems(visit)
        attributes = dict(h5.attrs)
    return arrays, attributes


# What differs between two runs of the same inputs: when and how long.
VOLATILE = {"created", "wall_time_s", "cpu_time_s"}


def assert_same_run(first: Path, second: Path) -> None:
    """Every dataset equal bit for bit (shape, dtype, bytes) and every attribute but the
    clock readings equal."""
    import numpy as np

    a, a_attrs = stored(first)
    b, b_attrs = stored(second)
    assert sorted(a) == sorted(b)
    for name in a:
        assert a[name].dtype == b[name].dtype and a[name].shape == b[name].shape, name
        assert a[name].tobytes() == b[name].tobytes(), f"{name} differs"
    assert set(a_attrs) == set(b_attrs)
    for name in set(a_attrs) - VOLATILE:
        assert np.array_equal(a_attrs[name], b_attrs[name]), (name, a_attrs[name],
                                                               b_attrs[name])


def examples(count: int) -> int:
    """``count`` hypothesis examples, times $RODSIM_ROBUST_SCALE (default 1) for deeper runs."""
    import os

    return max(1, round(count * float(os.environ.get("RODSIM_ROBUST_SCALE", "1"))))
