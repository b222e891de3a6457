"""numba, where it is installed (the ``fast`` extra), and how its cache treats our kernels.

``HAVE_NUMBA`` says whether numba is installed, without importing it (an import costs
~0.3 s, and more to load cached kernels: runs that compile nothing do not pay it);
``numba`` (an attribute read on first use) is the module, imported with the cache
locators below installed; ``jit(**options)`` compiles with numba and caches
(``cache=True``), or returns the plain Python function without it.

The cache. numba keys a cached function on its own source file only, but our kernels
call (and LLVM inlines) helpers from sibling modules: after an edit of a helper, a caller
in another file would load its stale machine code. ``FolderStampLocator`` therefore
stamps every kernel under ``rodsim/methods/`` with the contents of all the modules of its
folder that define compiled functions and of
``rodsim/rotations.py`` (whose series constants kernels read as globals), so an edit of
any of them recompiles the folder's kernels, and an edit of a stepper recompiles none.
Where the cache lives: ``__pycache__`` beside the source, or ``NUMBA_CACHE_DIR`` when
set (as numba's own locators decide). ``cached(kernels)`` tells whether numba's cache
holds compiled code of those kernels for the current sources (without compiling).

Interpreted twins. ``interpreted(kernel)`` is the kernel's own Python code run by the
interpreter, every kernel it calls replaced by that kernel's twin, so that nothing
compiles: the same operations in the same order. Kernels compiled without fastmath (the
chain's) and free of BLAS and LAPACK calls therefore give bit-identical results either
way (``tests/test_chain.py`` checks it), so a run may step interpreted while its kernels
are being compiled and give the result of the compiled run.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import re
import types
from pathlib import Path

HAVE_NUMBA = importlib.util.find_spec("numba") is not None  # numba is the 'fast' extra
_METHODS = Path(__file__).resolve().parent
_SHARED = (_METHODS.parent / "rotations.py",)


def __getattr__(name: str):
    if name == "numba":  # ``from rodsim.methods.compiled import numba`` imports it here
        return load_numba()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@functools.cache
def load_numba():
    """The numba module with our cache locators installed, or None without numba."""
    if not HAVE_NUMBA:
        return None
    import numba
    from numba.core import caching, event

    from rodsim.methods import compiling

    _install_locators(caching)
    compiling.install(event)  # the compile line (rodsim.methods.compiling)
    return numba


def jit(**options):
    """A decorator: ``numba.njit(cache=True, **options)``, or the function itself."""
    def decorate(function):
        numba = load_numba()
        if numba is None:
            return function
        return numba.njit(cache=True, **options)(function)
    return decorate


def is_kernel(value) -> bool:
    """Whether ``value`` is a numba dispatcher (a compiled kernel)."""
    numba = load_numba() if HAVE_NUMBA else None
    return numba is not None and isinstance(value, numba.core.dispatcher.Dispatcher)


_TWINS: dict = {}  # kernel -> its interpreted twin
_SCOPES: dict = {}  # id(module globals) -> the twins' globals of that module


def interpreted(kernel):
    """The interpreted twin of ``kernel`` (see the module docstring); anything else is
    returned as it is."""
    if not is_kernel(kernel):
        return kernel
    twin = _TWINS.get(kernel)
    if twin is not None:
        return twin
    code = kernel.py_func
    scope = _SCOPES.get(id(code.__globals__))
    fresh = scope is None
    if fresh:  # one copy of the module's globals, its kernels replaced by their twins
        scope = _SCOPES[id(code.__globals__)] = dict(code.__globals__)
    twin = types.FunctionType(code.__code__, scope, code.__name__, code.__defaults__,
                              code.__closure__)
    twin.__doc__, twin.__qualname__ = code.__doc__, code.__qualname__
    _TWINS[kernel] = twin
    if fresh:
        for name, value in list(scope.items()):
            scope[name] = interpreted(value)
    return twin


class Interpreted:
    """A module's kernels as their interpreted twins: ``Interpreted(module).name``."""

    def __init__(self, module) -> None:
        self._module = module

    def __getattr__(self, name: str):
        return interpreted(getattr(self._module, name))


def cached(kernels) -> bool:
    """Whether numba's cache holds compiled code of every kernel in ``kernels`` for the
    current sources (their index files list an overload under the current stamp)."""
    for kernel in kernels:
        cache = getattr(kernel, "_cache", None)
        index = getattr(cache, "_cache_file", None)
        if index is None or not index._load_index():  # numba internals, as the locators
            return False
    return True


# A module defines compiled functions when it decorates one (numba.njit, jit(...), or a
# decorator made by jit and named ``kernel``, as the chain's).
_KERNEL_MODULE = re.compile(rb"^[ \t]*@(numba\.njit|jit\(|kernel\b)", re.MULTILINE)


@functools.cache
def _folder_stamp(stamps: tuple) -> bytes:
    """sha256 over the kernel modules among ``stamps`` and the shared files; ``stamps``
    ((path, modification time, size) of every candidate) is the key, so an edit is seen."""
    shared = {str(path) for path in _SHARED}
    digest = hashlib.sha256()
    for path, _, _ in stamps:
        text = Path(path).read_bytes()
        if path in shared or _KERNEL_MODULE.search(text):
            digest.update(Path(path).name.encode())
            digest.update(text)
    return digest.digest()


def source_stamp(py_file: str) -> bytes:
    """The stamp of the kernels of ``py_file``'s folder (see the module docstring)."""
    files = sorted(Path(py_file).resolve().parent.glob("*.py")) + list(_SHARED)
    return _folder_stamp(tuple((str(path), os.stat(path).st_mtime_ns, os.stat(path).st_size)
                               for path in files))


def _inside_methods(py_file: str) -> bool:
    try:
        Path(py_file).resolve().relative_to(_METHODS)
    except ValueError:
        return False
    return True


class FolderStampLocator:
    """Mixin for numba's file-backed cache locators: the source stamp of a kernel under
    ``rodsim/methods/`` covers its whole folder (see the module docstring)."""

    def get_source_stamp(self):
        return source_stamp(self._py_file)

    @classmethod
    def from_function(cls, py_func, py_file):
        if not _inside_methods(py_file):
            return None
        return super().from_function(py_func, py_file)


def _install_locators(caching) -> None:
    """Put ``FolderStampLocator`` versions of numba's file-backed cache locators first, each
    before the numba locator it refines (NUMBA_CACHE_DIR keeps priority)."""
    class UserProvided(FolderStampLocator, caching.UserProvidedCacheLocator):
        pass

    class InTree(FolderStampLocator, caching.InTreeCacheLocator):
        pass

    caching.CacheImpl._locator_classes[:0] = [UserProvided, InTree]
