"""Saying that numba compiles, and compiling in the background.

A kernel that numba's cache does not hold is compiled at its first call (once per machine
and rodsim version; ``rodsim.methods.compiled`` says where the cache lives). While that
happens, one line on stderr names the method and how long its compile usually takes
(``USUAL_COMPILE_S``, measured on the 2-core development machine), with a progress bar by
elapsed time when stderr is a terminal: ``announce(method)`` names the method that the
compiles which follow belong to; the line comes with the first compile only (numba's
``numba:compile`` events: a kernel loaded from the cache sends none).

``compile_in_background(method, module)`` starts ``python -m module`` (which compiles
that method's kernels into the cache) as a detached process, at most one per method at a
time (a lock file in the cache), and returns its process id; ``RODSIM_BACKGROUND_COMPILE=0``
turns that off (``background_allowed``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

# Compile time of each method's kernels from an empty cache, s (2 cores, load ~1;
# pipelines/bench_cli.py measures them). linear_modal and linear_full compile nothing;
# modal_warping compiles only on graphs of vectorized.SMALL_NODES nodes or more.
USUAL_COMPILE_S = {"modal_chain": 45, "modal_warping": 90, "modal_warping_edges": 90,
                   "modal_warping_explicit": 45}
_IDLE_S = 0.5  # a bar closes when no compile has run for this long


class _Notice:
    """The compile line and its progress bar (see the module docstring)."""

    def __init__(self) -> None:
        self.method: str | None = None
        self.announced: set[str | None] = set()
        self.depth = 0
        self.idle_since = 0.0
        self.lock = threading.Lock()
        self.thread: threading.Thread | None = None

    def on_start(self, event) -> None:
        if not _ours(event):
            return
        with self.lock:
            self.depth += 1
            if self.depth > 1 or self.method in self.announced:
                return
            self.announced.add(self.method)
            usual = USUAL_COMPILE_S.get(self.method)
            what = f"{self.method}'s kernels" if self.method else "numba kernels"
            how_long = f"usually about {usual} s on 2 cores" if usual else "a minute or more"
            print(f"rodsim: compiling {what} into numba's cache (once per machine and rodsim "
                  f"version; {how_long}; {cache_folder()})", file=sys.stderr, flush=True)
            if sys.stderr.isatty() and (self.thread is None or not self.thread.is_alive()):
                self.thread = threading.Thread(target=self._bar, args=(usual or 60,),
                                               daemon=True)
                self.thread.start()

    def on_end(self, event) -> None:
        if _ours(event):
            with self.lock:
                self.depth -= 1
                self.idle_since = time.perf_counter()

    def _bar(self, usual: float) -> None:
        from rodsim.progress import progress

        bar = progress(int(usual), "compiling", unit="s")
        started = shown = time.perf_counter()
        while True:
            time.sleep(0.25)
            now = time.perf_counter()
            with self.lock:
                if self.depth == 0 and now - self.idle_since > _IDLE_S:
                    break
            elapsed = int(min(now - started, usual - 1))
            if elapsed > shown - started:
                bar.update(elapsed - int(shown - started))
                shown = started + elapsed
        bar.close()


_NOTICE = _Notice()


def _ours(event) -> bool:
    dispatcher = event.data.get("dispatcher")
    module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
    return module.startswith("rodsim.methods")


def install(event_module) -> None:
    """Listen to numba's compile events (``rodsim.methods.compiled`` calls this once)."""
    class Listener(event_module.Listener):
        def on_start(self, event):
            _NOTICE.on_start(event)

        def on_end(self, event):
            _NOTICE.on_end(event)

    event_module.register("numba:compile", Listener())


def announce(method: str) -> None:
    """The compiles that follow are ``method``'s (the line names it)."""
    _NOTICE.method = method


def cache_folder() -> str:
    """Where numba caches our kernels, in words."""
    folder = os.environ.get("NUMBA_CACHE_DIR")
    return f"NUMBA_CACHE_DIR={folder}" if folder else "__pycache__ beside the sources"


def _lock_path(method: str) -> Path:
    folder = os.environ.get("NUMBA_CACHE_DIR") or str(Path(__file__).resolve().parent
                                                      / "__pycache__")
    return Path(folder) / f"rodsim-compiling-{method}.lock"


def background_allowed() -> bool:
    """False when ``RODSIM_BACKGROUND_COMPILE=0``: no detached compile (batch systems, the
    test suite); a run then compiles what it needs itself."""
    return os.environ.get("RODSIM_BACKGROUND_COMPILE", "1") != "0"


def compile_in_background(method: str, module: str) -> int | None:
    """Start ``python -m module`` detached (it outlives this process; its output goes to a
    log beside the lock file); returns its pid, or None when one is already compiling
    ``method`` or it could not be started."""
    import fcntl

    lock = _lock_path(method)
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        handle = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # held: another process compiles it now
        os.close(handle)
        return None
    try:
        with open(lock.with_suffix(".log"), "w") as log:
            # The child inherits the locked descriptor and holds it until it exits.
            child = subprocess.Popen([sys.executable, "-m", module], stdin=subprocess.DEVNULL,
                                     stdout=log, stderr=subprocess.STDOUT,
                                     start_new_session=True, pass_fds=(handle,))
    except OSError:
        return None
    finally:
        os.close(handle)
    return child.pid
