"""Render worker processes: the batches the worker threads would render, rendered in
processes of their own, so that two cores are not held back by one GIL (numpy takes and
drops it on every call: two threads render the Cornell box ~1.8x faster than one at the core's
batch size, ~1.3x at the add-on's; two processes ~1.9x at either).

A worker is a fresh Python (this interpreter, the parent's sys.path) connected to the parent
by a socket pair. Per render it gets the scene and the settings, builds its own PreparedScene
(its own Embree scene), and then renders batches by number: each answer is the batch's film
sums (film.BatchSums) and the rays and Embree seconds it took. The parent adds the sums in
batch order, so the image is bit for bit the one threads render. Workers outlive a render
(starting one costs ~0.3 s of imports) and exit when the parent's end of the socket closes.

POSIX only (the socket is handed down as a file descriptor); elsewhere renders use threads."""
from __future__ import annotations

import atexit
import os
import pickle
import socket
import subprocess
import sys
import threading
import time
import traceback
from multiprocessing.connection import Connection

START_TIMEOUT = 60.0     # seconds for a worker to import numpy, embreex and the core

# The worker's sys.path: its own standard library (it may be another build of this Python
# version: Debian's Blender embeds the system's libpython but names whatever python3.11 is on
# PATH as sys.executable), then the parent's entries outside the parent's standard library.
# The folder holding this package comes first: the parent may import it through a path hook
# (an editable install), which a Python started with -S (no site) does not have.
# When the core is a subpackage (an add-on's vendored copy), its parent packages come as
# bare stand-ins with the parent's __path__: their __init__ may need Blender, and a package
# Blender makes at run time (an extension's bl_ext.<repo>) has no folder to import it from.
_BOOT = ("import sys, pickle, types; boot = pickle.load(sys.stdin.buffer); "
         "sys.path[:] = [boot['root']] + sys.path + [p for p in boot['path'] if p not in sys.path]\n"
         "for name, path in boot['packages']:\n"
         "    sys.modules[name] = types.ModuleType(name); sys.modules[name].__path__ = path\n"
         "import importlib; importlib.import_module(boot['module']).serve(boot['fd'])")


class WorkerError(RuntimeError):
    """A worker could not start, or died: the render goes on in threads."""


class _Worker:
    def __init__(self):
        parent, child = socket.socketpair()
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        try:
            self.proc = subprocess.Popen([sys.executable, "-S", "-c", _BOOT], stdin=subprocess.PIPE,
                                         pass_fds=(child.fileno(),), env=env, close_fds=True)
        except OSError as e:
            parent.close()
            child.close()
            raise WorkerError(f"cannot start {sys.executable!r}: {e}") from None
        stdlib = (sys.base_prefix, sys.base_exec_prefix)
        path = [p for p in sys.path if not (os.path.isabs(p) and p.startswith(stdlib) and "-packages" not in p)]
        package = __spec__.name.rpartition(".")[0] if __spec__ else "core"
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        for _ in range(package.count(".")):     # core vendored as a subpackage: go up further
            root = os.path.dirname(root)
        parents = package.split(".")[:-1]
        packages = [(n, list(getattr(sys.modules[n], "__path__", ()))) for n in
                    (".".join(parents[:i + 1]) for i in range(len(parents))) if n in sys.modules]
        boot = {"path": path, "root": root, "module": __spec__.name if __spec__ else "core.workers",
                "packages": packages, "fd": child.fileno()}
        self.proc.stdin.write(pickle.dumps(boot))
        self.proc.stdin.close()
        child.close()
        self.conn = Connection(parent.detach())
        t0 = time.monotonic()
        while not self.conn.poll(0.05):
            if self.proc.poll() is not None or time.monotonic() - t0 > START_TIMEOUT:
                break
        try:
            msg = self.conn.recv() if self.conn.poll(0) else ("timeout",)
        except (EOFError, OSError):
            msg = ("exited",)
        if msg[0] in ("timeout", "exited"):
            self.close()
            code = self.proc.poll()
            raise WorkerError(f"a render worker ({sys.executable}) did not start "
                              + (f"within {START_TIMEOUT:.0f} s" if code is None else
                                 f"(exit code {code}; its error is printed above)"))
        if msg[0] != "ready":
            self.close()
            raise WorkerError(f"a render worker failed to start: {msg[1]}")

    def _died(self) -> WorkerError:
        try:
            code = self.proc.wait(timeout=1)
        except subprocess.TimeoutExpired:
            code = None
        return WorkerError("a render worker exited" + (f" (exit code {code})" if code is not None else ""))

    def _recv(self):
        try:
            return self.conn.recv()
        except (EOFError, OSError):
            raise self._died() from None

    def call(self, *msg):
        try:
            self.conn.send(msg)
        except OSError:
            raise self._died() from None
        reply = self._recv()
        if reply[0] == "error":
            raise reply[1]
        return reply[1:]

    def close(self):
        try:
            self.conn.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()


class WorkerPool:
    """n workers; `load` gives them a render, `run(b)` renders batch b on an idle one
    (call it from n threads at a time: each call holds one worker until its batch is back)."""

    def __init__(self, n: int):
        self.workers = []
        try:
            for _ in range(n):
                self.workers.append(_Worker())
        except WorkerError:
            self.close()
            raise
        self._idle = list(self.workers)
        self._cond = threading.Condition()
        self.broken = False

    def load(self, scene, settings, plan, films) -> None:
        """Send the render to every worker; each builds its PreparedScene (in parallel)."""
        blob = pickle.dumps((scene, settings, plan, films), protocol=pickle.HIGHEST_PROTOCOL)
        try:
            for w in self.workers:
                w.conn.send(("load", blob))
            for w in self.workers:
                reply = w._recv()
                if reply[0] == "error":
                    raise reply[1]
        except WorkerError:
            self.broken = True
            raise

    def unload(self) -> None:
        """Let the workers drop the render (its scene and Embree scene) until the next one."""
        try:
            for w in self.workers:
                w.call("unload")
        except WorkerError:
            self.broken = True

    def run(self, b: int):
        """(BatchSums, rays by kind, Embree seconds) of batch b."""
        with self._cond:
            while not self._idle:
                self._cond.wait()
            w = self._idle.pop()
        try:
            return w.call("batch", b)
        except WorkerError:
            self.broken = True
            raise
        finally:
            with self._cond:
                self._idle.append(w)
                self._cond.notify()

    def close(self) -> None:
        for w in self.workers:
            w.close()
        self.workers = []


_POOL: WorkerPool | None = None
_POOL_LOCK = threading.Lock()


_LEASE = threading.Lock()   # one render at a time holds the workers


def lease(n: int) -> WorkerPool:
    """The shared pool of n workers (started on first use, restarted if one died), held by
    the caller until `release`. A second render running at the same time gets WorkerError
    (and renders with threads)."""
    global _POOL
    if not _LEASE.acquire(blocking=False):
        raise WorkerError("the workers are busy with another render")
    try:
        with _POOL_LOCK:
            if _POOL is not None and (_POOL.broken or len(_POOL.workers) != n):
                _POOL.close()
                _POOL = None
            if _POOL is None:
                _POOL = WorkerPool(n)
            return _POOL
    except BaseException:
        _LEASE.release()
        raise


def release(pool: WorkerPool | None) -> None:
    """End a lease: the workers drop the render's scene."""
    if pool is not None and not pool.broken:
        pool.unload()
    _LEASE.release()


@atexit.register
def shutdown() -> None:
    """Stop the workers (they would also stop on their own when this process exits)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is not None:
            _POOL.close()
            _POOL = None


def running(n: int) -> bool:
    """True when a pool of n live workers is already started."""
    pool = _POOL
    return pool is not None and not pool.broken and len(pool.workers) == n


def available() -> bool:
    return os.name == "posix" and bool(sys.executable)


# ---- the worker's side -------------------------------------------------------------------

def serve(fd: int) -> None:
    conn = Connection(fd)
    try:
        from .prepared import PreparedScene
        from .render import render_batch_sums
    except Exception as e:                  # noqa: BLE001 - reported to the parent
        conn.send(("failed", f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready",))
    job = None
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        try:
            if msg[0] == "load":
                scene, settings, plan, films = pickle.loads(msg[1])
                job = (PreparedScene(scene), settings, plan, films)
                reply = ("ok",)
            elif msg[0] == "unload":
                job = None
                reply = ("ok",)
            else:
                prep, settings, plan, films = job
                accel = prep.accel
                counts0, seconds0 = dict(accel.counts), accel.seconds
                sums = render_batch_sums(prep, settings, plan, films, msg[1])
                rays = {k: accel.counts[k] - counts0[k] for k in counts0}
                reply = ("ok", sums, rays, accel.seconds - seconds0)
        except Exception as e:              # noqa: BLE001 - re-raised in the parent
            reply = ("error", _portable(e))
        conn.send(reply)


def _portable(e: Exception) -> Exception:
    """The exception itself if it pickles (a SceneError stays a SceneError), else a
    RuntimeError with its traceback."""
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:                       # noqa: BLE001
        return RuntimeError("".join(traceback.format_exception(e)))
