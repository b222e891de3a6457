"""Kernels compiled ahead of time: a method's entry points as one C extension module.

Why: a warm run that loads numba's cached kernels still imports numba (0.35 s) and
initializes its compiler (0.5 s) before the first step, several times a small run's
stepping. numba's ahead-of-time compiler (``numba.pycc``) writes the same kernels as a
plain extension module that imports in a millisecond without numba.

``build(name, entry_points)`` exports each entry point (a numba dispatcher, called once
already so that it has exactly one compiled signature) under ``<module>_<function>`` with
that signature, compiled for this machine's CPU, into ``folder()/<name>_<stamp>``
(``stamp``: the entry points' sources, numpy's and numba's versions, the CPU). ``load(name,
kernel_file)`` imports the module of the current stamp or returns None: it needs neither
numba nor the kernel modules. The folder is the numba cache's (``NUMBA_CACHE_DIR``, else
``rodsim/methods/__pycache__``), so what clears one clears both. Building needs a C
compiler (pycc compiles numba's helper C sources); ``numba.pycc`` is marked "pending
deprecation" since numba 0.57: where it is gone, the build fails and is recorded
(``record_failure``), and runs load numba's cache as before. pycc compiles an exported
function's own body with numba's default options (``error_model="python"``: a division
by zero raises), its callees with theirs: an entry point should leave its arithmetic to
the kernels it calls (the chain's divide only by constants); the tests compare the module
with numba's kernels bit for bit.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import os
import platform
import shutil
import sys
import sysconfig
import tempfile
import types
import warnings
from pathlib import Path

import numpy as np

from rodsim.methods import compiled

_METHODS = Path(__file__).resolve().parent


def folder() -> Path:
    """Where the modules live: beside numba's cache of our kernels."""
    cache = os.environ.get("NUMBA_CACHE_DIR")
    return (Path(cache) if cache else _METHODS / "__pycache__") / "rodsim-ahead"


def _numba_version() -> str:
    spec = importlib.util.find_spec("numba")  # its folder's version file, without importing
    if spec is None or spec.origin is None:
        return "none"
    version_file = Path(spec.origin).parent / "_version.py"
    return version_file.read_text() if version_file.exists() else spec.origin


@functools.cache
def _cpu() -> str:
    """The machine and its CPU's features (the module is compiled for this CPU: a cache
    folder shared by machines of other CPUs must not load it)."""
    features = ""
    try:
        with open("/proc/cpuinfo") as info:
            features = next((line for line in info if line.startswith(("flags", "Features"))),
                            "")
    except OSError:
        pass
    return f"{platform.machine()} {platform.processor()} {features}"


def stamp(kernel_file: str) -> str:
    """16 hex digits over the kernel folder's sources (``compiled``'s folder stamp),
    numpy's and numba's versions and the CPU (``_cpu``)."""
    digest = hashlib.sha256(compiled.source_stamp(kernel_file))
    digest.update(np.__version__.encode())
    digest.update(_numba_version().encode())
    digest.update(_cpu().encode())
    return digest.hexdigest()[:16]


def _path(name: str, kernel_file: str) -> Path:
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    return folder() / f"{name}_{stamp(kernel_file)}{suffix}"


def load(name: str, kernel_file: str) -> types.ModuleType | None:
    """The module ``build`` wrote for the current sources, imported, or None."""
    path = _path(name, kernel_file)
    if not path.exists():
        return None
    module_name = path.name.split(".")[0]
    if module_name in sys.modules:
        return sys.modules[module_name]
    loader = importlib.machinery.ExtensionFileLoader(module_name, str(path))
    spec = importlib.util.spec_from_file_location(module_name, path, loader=loader)
    try:
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
    except ImportError:  # a truncated or foreign file: as if absent
        return None
    sys.modules[module_name] = module
    return module


def export_name(kernel) -> str:
    """``<module>_<function>`` of a kernel, its name in the built module."""
    return f"{kernel.py_func.__module__.rsplit('.', 1)[-1]}_{kernel.py_func.__name__}"


def build(name: str, entry_points, kernel_file: str) -> Path:
    """Compile ``entry_points`` (dispatchers, each with one compiled signature) into the
    module ``load(name, kernel_file)`` finds; returns its path. Written to a temporary
    folder and moved into place, so a reader never sees half a module."""
    with warnings.catch_warnings():  # pycc is "pending deprecation" since numba 0.57
        warnings.simplefilter("ignore")
        from numba.pycc import CC

    target = _path(name, kernel_file)
    module_name = target.name.split(".")[0]
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="rodsim-ahead-", dir=target.parent) as work:
        cc = CC(module_name)
        cc.output_dir = work
        cc.target_cpu = "host"  # the cache is this machine's
        cc.verbose = False
        for kernel in entry_points:
            signatures = kernel.nopython_signatures
            if len(signatures) != 1:
                raise RuntimeError(f"{export_name(kernel)}: {len(signatures)} compiled "
                                   "signatures, one expected")
            cc.export(export_name(kernel), signatures[0])(kernel.py_func)
        cc.compile()
        built = next(Path(work).glob(f"{module_name}*"))
        staged = target.with_name(f".{target.name}.{os.getpid()}")
        shutil.move(str(built), staged)
        os.replace(staged, target)
    return target


def _failure_path(name: str, kernel_file: str) -> Path:
    return _path(name, kernel_file).with_suffix(".failed")


def failed(name: str, kernel_file: str) -> bool:
    """Whether building the module for the current sources failed before."""
    return _failure_path(name, kernel_file).exists()


def record_failure(name: str, kernel_file: str, error: BaseException) -> None:
    """Note that the build failed (with why), so that runs stop asking for it."""
    path = _failure_path(name, kernel_file)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"{type(error).__name__}: {error}\n")


class Namespace:
    """A kernel module's entry points, read from a built module: ``Namespace(built,
    "newton").chain_steps`` is ``built.newton_chain_steps``."""

    def __init__(self, built: types.ModuleType, module: str) -> None:
        prefix = f"{module}_"
        for name in dir(built):
            if name.startswith(prefix):
                setattr(self, name[len(prefix):], getattr(built, name))
