"""Import isolation (SPEC section 3): a stage imports only what it needs.

Each check runs the CLI in-process inside a fresh interpreter and then inspects
``sys.modules``, so that modules other tests imported cannot hide or fake a leak.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MESH_LIBRARIES = ("trimesh", "meshio")
RENDER_LIBRARIES = ("pyrender", "OpenGL")

PROBE = """\
import json, sys
from rodsim.cli import main
code = main(sys.argv[1:])
top = sorted({name.split(".")[0] for name in sys.modules})
ours = sorted(name for name in sys.modules if name.startswith("rodsim."))
print(json.dumps({"code": code, "modules": top, "rodsim": ours}))
"""


def imported_by(*arguments: str, ours: bool = False, env: dict | None = None):
    """(exit code, top-level modules imported) of ``rodsim ARGUMENTS`` in a fresh
    interpreter (with ``env`` added to its environment); with ``ours`` also the
    ``rodsim.*`` modules."""
    result = subprocess.run([sys.executable, "-c", PROBE, *arguments], capture_output=True,
                            text=True, cwd=ROOT, check=True, env={**os.environ, **(env or {})})
    report = json.loads(result.stdout.strip().splitlines()[-1])
    if ours:
        return report["code"], set(report["modules"]), set(report["rodsim"])
    return report["code"], set(report["modules"])


def test_building_a_procedural_rod_imports_no_mesh_or_render_library(tmp_path):
    code, modules = imported_by("build", "--config", "configs/structures/paper_rod.yaml",
                                "-o", str(tmp_path / "rod.h5"))
    assert code == 0
    assert not modules & set(MESH_LIBRARIES + RENDER_LIBRARIES), modules
    assert "h5py" in modules  # the probe did see the libraries the build really used


@pytest.mark.parametrize("mesh", ["configs/meshes/cgal_dino.off",
                                  "configs/meshes/curves/rc_curves2x.obj"])
def test_building_obj_and_off_meshes_imports_no_render_library(tmp_path, mesh):
    config = tmp_path / "mesh.yaml"
    config.write_text("geometry:\n  mesh: {}\nsection: {shape: circle, diameter: 0.004}\n"
                      "material: {density: 1100, youngs_modulus: 11.0e6}\n")
    code, modules = imported_by("build", mesh, "--config", str(config),
                                "-o", str(tmp_path / "mesh.h5"))
    assert code == 0
    assert not modules & set(RENDER_LIBRARIES), modules
    # OBJ and OFF have their own parsers: the loaders are not needed either
    assert not modules & set(MESH_LIBRARIES), modules


def test_the_command_line_parser_imports_no_heavy_library():
    code, modules = imported_by("--help")
    assert code == 0
    assert not modules & set(MESH_LIBRARIES + RENDER_LIBRARIES + ("matplotlib", "h5py")), \
        modules


# Compiled kernels (and what loading them imports): a small modal run needs none.
KERNEL_MODULES = ("rodsim.methods.chain.", "rodsim.methods.warping.block",
                  "rodsim.methods.warping.kernels", "rodsim.methods.warping.components")
HEAVY = ("numba", "llvmlite", "scipy", "matplotlib") + MESH_LIBRARIES + RENDER_LIBRARIES


@pytest.fixture(scope="module")
def paper_rod(tmp_path_factory):
    folder = tmp_path_factory.mktemp("paper_rod")
    config = ROOT / "configs" / "structures" / "paper_rod.yaml"
    for arguments in (["build", "--config", config, "-o", folder / "rod.h5"],
                      ["modes", folder / "rod.h5", "--config", config, "-o", folder / "modes.h5"]):
        subprocess.run([sys.executable, "-m", "rodsim", *map(str, arguments)], cwd=ROOT,
                       check=True, capture_output=True)
    return folder


@pytest.mark.parametrize("method", ["linear_modal", "modal_warping"])
def test_a_small_modal_run_imports_no_kernel_module_numba_or_scipy(paper_rod, method):
    """``rodsim run`` of the paper rod (32 nodes: modal_warping's numpy kernels) imports no
    compiled kernel module, no numba, no scipy, no plotting, mesh or render library."""
    scenario = paper_rod / f"{method}.yaml"
    scenario.write_text(f"loads: {{gravity: [0, -9.8, 0]}}\ntime: {{dt: 0.01, steps: 5}}\n"
                        f"method: {method}\n")
    code, modules, ours = imported_by("run", str(scenario), "--graph", str(paper_rod / "rod.h5"),
                                      "--modes", str(paper_rod / "modes.h5"),
                                      "-o", str(paper_rod / f"{method}.traj.h5"), ours=True)
    assert code == 0
    assert not modules & set(HEAVY), modules & set(HEAVY)
    assert not {name for name in ours if name.startswith(KERNEL_MODULES)}, ours
    assert "rodsim.simulate" in ours and "h5py" in modules  # the probe saw the run


def test_a_warm_modal_chain_run_steps_ahead_of_time_without_numba_or_scipy(paper_rod,
                                                                           ahead_cache):
    """With the ahead-of-time module in the cache (``rodsim.methods.ahead``), ``rodsim run``
    of the paper rod with modal_chain imports neither numba nor the chain's kernel modules
    nor scipy: its start is a linear_modal run's."""
    scenario = paper_rod / "modal_chain.yaml"
    scenario.write_text("loads: {gravity: [0, -9.8, 0]}\ntime: {dt: 0.01, steps: 5}\n"
                        "method: modal_chain\n")
    output = paper_rod / "modal_chain.traj.h5"
    code, modules, ours = imported_by("run", str(scenario), "--graph", str(paper_rod / "rod.h5"),
                                      "--modes", str(paper_rod / "modes.h5"), "-o", str(output),
                                      ours=True, env={"NUMBA_CACHE_DIR": str(ahead_cache)})
    assert code == 0
    assert not modules & set(HEAVY), modules & set(HEAVY)
    kernels = {f"rodsim.methods.chain.{name}" for name in ("kinematics", "mechanics", "newton",
                                                           "series")}
    assert not ours & kernels, ours & kernels
    assert "rodsim.methods.chain.stepper" in ours  # the probe saw the chain run
    import h5py

    with h5py.File(output, "r") as h5:
        assert h5.attrs["kernels"] == "ahead"
