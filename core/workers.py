"""Render worker processes: the batches the worker threads would render, rendered in
processes of their own, so that the cores are not held back by one GIL (numpy's calls and
the orchestration between kernels take it: on two cores, two threads render the Cornell box
at the add-on's batch size 1.5x (BPT) to 1.9x (PT) as fast as one, two processes 5-15% faster
than two threads once started; starting one takes ~1.6 s of a core).

A worker is a fresh Python (this interpreter, the parent's sys.path) connected to the parent
by a socket pair. Per render it gets the scene and the settings, builds its own PreparedScene
(its own Embree scene), and then renders batches by number: each answer is the batch's film
sums (film.BatchSums) and the rays and Embree seconds it took. The parent adds the sums in
batch order, so the image is bit for bit the one threads render. Workers outlive a render
(starting one costs ~1.6 s of a core: Python, the imports, the kernels) and exit, quietly, when the parent's end of the socket
closes; they ignore Ctrl-C (the terminal sends it to them too: the parent decides).

The parent never waits on a worker without a limit: every wait polls (POLL seconds) whether
the render still wants the answer (cancel) and whether the worker is still answering (a
stalled worker is killed and its batch rendered elsewhere). An answer the render stopped
waiting for is read and dropped before the worker's next one (`_Worker.reply`).

POSIX only (the socket is handed down as a file descriptor); elsewhere renders use threads."""
from __future__ import annotations

import atexit
import os
import pickle
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import traceback
from multiprocessing.connection import Connection

POLL = 0.1               # seconds between the checks of a wait on a worker
FIRST_BATCH_SECONDS = 600.0  # at least, for a worker's first batch after a load: with a cold kernel
# cache it compiles every kernel it runs (a minute or two on two busy cores, once per install)
START_TIMEOUT = FIRST_BATCH_SECONDS  # for a worker to import numpy, embreex and the core and to
# load its kernels (~1 s; with a cold cache it compiles them, see render.warm_kernels)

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
         "import importlib; getattr(importlib.import_module(boot['module']), boot['entry'])(*boot['args'])")


def boot(module: str, entry: str, *args) -> bytes:
    """What a Python started as `sys.executable -S -c _BOOT` reads on its stdin to call
    core.<module>.<entry>(*args) with this process's packages (see _BOOT)."""
    stdlib = (sys.base_prefix, sys.base_exec_prefix)
    path = [p for p in sys.path if not (os.path.isabs(p) and p.startswith(stdlib) and "-packages" not in p)]
    package = __spec__.name.rpartition(".")[0] if __spec__ else "core"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for _ in range(package.count(".")):     # core vendored as a subpackage: go up further
        root = os.path.dirname(root)
    parents = package.split(".")[:-1]
    packages = [(n, list(getattr(sys.modules[n], "__path__", ()))) for n in
                (".".join(parents[:i + 1]) for i in range(len(parents))) if n in sys.modules]
    return pickle.dumps({"path": path, "root": root, "module": f"{package}.{module}", "entry": entry,
                         "packages": packages, "args": args})


class WorkerError(RuntimeError):
    """A worker could not start, or died: the render goes on in threads."""


class WorkerStalled(WorkerError):
    """A worker did not answer in time (stopped, or stuck); it has been killed."""


class Abandoned(Exception):
    """The render no longer wants the answer (cancelled, or ended): the wait was given up."""


def _never() -> bool:
    return False


class _Worker:
    """The parent's end of one worker. Messages are framed as multiprocessing.Connection
    frames them (the worker reads and writes with one), but read and written here through
    the socket with a timeout, so that no wait, even one on half a message from a worker
    stopped mid-answer, lasts longer than POLL without looking at abort and the limit."""

    def __init__(self, warm=()):
        parent, child = socket.socketpair()
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        try:
            self.proc = subprocess.Popen([sys.executable, "-S", "-c", _BOOT], stdin=subprocess.PIPE,
                                         pass_fds=(child.fileno(),), env=env, close_fds=True)
        except OSError as e:
            parent.close()
            child.close()
            raise WorkerError(f"cannot start {sys.executable!r}: {e}") from None
        self.proc.stdin.write(boot("workers", "serve", child.fileno(), tuple(warm)))
        self.proc.stdin.close()
        child.close()
        self.sock = parent
        self.sock.settimeout(POLL)
        self._buf = bytearray()     # bytes read and not yet a whole message
        self.sent = self.got = 0    # messages sent, answers read (`reply` drops stale answers)
        self._started()

    def _started(self) -> None:
        try:
            msg = self._message(self._waiter(limit=lambda: START_TIMEOUT, started=True))
        except WorkerError:
            self.kill()
            code = self.proc.poll()
            raise WorkerError(f"a render worker ({sys.executable}) did not start "
                              + (f"within {START_TIMEOUT:.0f} s" if code in (None, -signal.SIGKILL) else
                                 f"(exit code {code}; its error is printed above)")) from None
        if msg[0] != "ready":
            self.close()
            raise WorkerError(f"a render worker failed to start: {msg[1]}")
        self.warmed = msg[1]        # the integrators whose kernels it loaded before it was ready
        self.known = set(self.warmed)   # ... and those it has rendered a batch of since

    def _died(self) -> WorkerError:
        try:
            code = self.proc.wait(timeout=1)
        except subprocess.TimeoutExpired:
            code = None
        return WorkerError("a render worker exited" + (f" (exit code {code})" if code is not None else ""))

    def _waiter(self, abort=_never, limit=None, started=False):
        """What a wait does every POLL s: Abandoned when abort() is true, WorkerStalled
        (after killing the worker) past limit() seconds, re-read each time (it may change)."""
        t0 = time.monotonic()

        def wait():
            if abort():
                raise Abandoned()
            waited = time.monotonic() - t0
            if started and self.proc.poll() is not None:
                raise self._died()
            if limit is not None and waited > limit():
                self.kill()
                raise WorkerStalled(f"a render worker stopped answering (nothing in {waited:.1f} s); it was stopped")
        return wait

    def _frame(self):
        """The first whole message in the buffer (Connection's framing), or None."""
        buf = self._buf
        if len(buf) < 4:
            return None
        size, head = struct.unpack("!i", buf[:4])[0], 4
        if size == -1:                      # over 2 GB: an 8-byte size follows
            if len(buf) < 12:
                return None
            size, head = struct.unpack("!Q", buf[4:12])[0], 12
        if len(buf) < head + size:
            return None
        data = bytes(buf[head:head + size])
        del buf[:head + size]
        return pickle.loads(data)

    def _message(self, wait):
        while True:
            msg = self._frame()
            if msg is not None:
                return msg
            try:
                chunk = self.sock.recv(1 << 16)     # a small buffer: waits hold one each
            except (socket.timeout, BlockingIOError, InterruptedError):
                wait()
                continue
            except OSError:
                raise self._died() from None
            if not chunk:
                raise self._died()
            self._buf += chunk

    def send(self, *msg, abort=_never, limit=None) -> int:
        """Send a message; returns its number, which `reply` waits for. A message given up
        halfway would leave the worker reading garbage: the worker is killed then."""
        data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
        head = struct.pack("!i", len(data)) if len(data) <= 0x7FFFFFFF else struct.pack("!iQ", -1, len(data))
        view, pos, wait = memoryview(head + data), 0, self._waiter(abort, limit)
        while pos < len(view):
            try:
                pos += self.sock.send(view[pos:])
            except (socket.timeout, BlockingIOError, InterruptedError):
                try:
                    wait()
                except Abandoned:
                    self.kill()
                    raise
            except OSError:
                raise self._died() from None
        self.sent += 1
        return self.sent

    def reply(self, number: int, abort=_never, limit=None):
        """The answer to message `number` (answers to earlier ones, which a render gave up
        on, are dropped). Abandoned when abort() turns true (the answer is read before the
        next one), WorkerStalled past limit() seconds (see _waiter)."""
        wait = self._waiter(abort, limit)
        reply = None
        while self.got < number:
            reply = self._message(wait)
            self.got += 1
        return reply

    def call(self, *msg, abort=_never, limit=None):
        reply = self.reply(self.send(*msg, abort=abort, limit=limit), abort, limit)
        if reply[0] == "error":
            raise reply[1]
        return reply[1:]

    def kill(self):
        try:
            self.proc.kill()        # SIGKILL ends a stopped process too
        except OSError:
            pass
        self.close()

    def close(self):
        try:
            self.sock.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()


class WorkerPool:
    """n workers; `load` gives them a render, `run(b)` renders batch b on an idle one
    (call it from n threads at a time: each call holds one worker until its batch is back).
    A worker that dies or stalls leaves the pool (which is then `broken`: the next lease
    starts a new one); the others go on."""

    def __init__(self, n: int, warm=()):
        self.workers = []
        try:
            for _ in range(n):
                self.workers.append(_Worker(warm))
        except WorkerError:
            self.close()
            raise
        self.n = n
        self._idle = list(self.workers)
        self._cond = threading.Condition()
        self.broken = False
        self.closing = False        # the lease is ending: no worker is handed out any more
        self._fresh = set()         # loaded, and their kernels of its integrator may still load
        self._integrator = None     # of the render loaded

    def _drop(self, w: _Worker) -> None:
        """Take a failed worker out of the pool (killed: it may be stopped, not dead)."""
        with self._cond:
            self.broken = True
            if w in self.workers:
                self.workers.remove(w)
            if w in self._idle:
                self._idle.remove(w)
            self._cond.notify_all()
        w.kill()

    def load(self, scene, settings, plan, films, abort=_never, limit=None) -> list:
        """Send the render to every worker; each builds its PreparedScene (in parallel).
        A worker that stalls or dies here leaves the pool (returns what happened to each);
        WorkerError when none is left."""
        blob = pickle.dumps((scene, settings, plan, films), protocol=pickle.HIGHEST_PROTOCOL)
        sent, lost = [], []
        for w in list(self.workers):
            try:
                sent.append((w, w.send("load", blob, abort=abort, limit=limit)))
            except WorkerError as e:
                self._drop(w)
                lost.append(str(e))
        for w, number in sent:
            try:
                reply = w.reply(number, abort, limit)
            except WorkerError as e:
                self._drop(w)
                lost.append(str(e))
                continue
            if reply[0] == "error":
                raise reply[1]
            if settings.integrator not in w.known:
                self._fresh.add(w)
        self._integrator = settings.integrator
        if not self.workers:
            raise WorkerError("; ".join(lost) or "no render worker answered")
        return lost

    def unload(self) -> None:
        """Let the workers drop the render (its scene and Embree scene) until the next one.
        Their answers are not waited for (the next `reply` drops them)."""
        for w in list(self.workers):
            try:            # a small message: only a worker that stopped reading fills the socket
                w.send("unload", limit=lambda: 10 * POLL)
            except WorkerError:
                self._drop(w)

    def settle(self, timeout: float) -> bool:
        """Wait until no thread holds a worker (after an abort they let go within POLL);
        from then on none is handed out (`run` gives up), so that nothing but the release
        talks to them."""
        with self._cond:
            idle = self._cond.wait_for(lambda: len(self._idle) == len(self.workers), timeout)
            self.closing = self.closing or idle
            return idle

    def reopen(self) -> None:
        """A new lease: workers are handed out again."""
        with self._cond:
            self.closing = False

    def run(self, b: int, abort=_never, limit=None):
        """(BatchSums, rays by kind, Embree seconds) of batch b; None when no worker is idle
        and the pool has lost some (the caller renders the batch itself). Abandoned when
        abort() turns true; WorkerError (the worker has left the pool) when it fails."""
        with self._cond:
            while True:
                if self.closing or abort():
                    raise Abandoned()
                if self._idle:
                    break
                if len(self.workers) < self.n:
                    return None
                self._cond.wait(POLL)
            w = self._idle.pop()
            if w in self._fresh:        # its first batch of this integrator also loads (or compiles) its kernels
                self._fresh.discard(w)
                limit = _first_batch_limit(limit)
        try:
            out = w.call("batch", b, abort=abort, limit=limit)
        except WorkerError:
            self._drop(w)
            raise
        except BaseException:
            self._give_back(w)
            raise
        w.known.add(self._integrator)
        self._give_back(w)
        return out

    def _give_back(self, w: _Worker) -> None:
        with self._cond:
            if w in self.workers:
                self._idle.append(w)
            self._cond.notify_all()

    def close(self) -> None:
        for w in self.workers:
            w.close()
        self.workers = []


def _first_batch_limit(limit):
    if limit is None:
        return None
    return lambda: max(FIRST_BATCH_SECONDS, limit())


_POOL: WorkerPool | None = None
_POOL_LOCK = threading.Lock()
_PRESTARTING = 0                # the size of a pool prestart is starting, else 0


_LEASE = threading.Lock()       # one render at a time holds the workers
_SETTLING = threading.Event()   # a released pool's workers are finishing what they were asked


def lease(n: int, abort=_never) -> WorkerPool:
    """The shared pool of n workers (started on first use, restarted if one died), held by
    the caller until `release`. A second render running at the same time gets WorkerError
    (and renders with threads); one that comes while the last render's workers settle
    waits for them (Abandoned if abort() turns true meanwhile)."""
    global _POOL
    while not _LEASE.acquire(timeout=POLL):
        if not _SETTLING.is_set():
            raise WorkerError("the workers are busy with another render")
        if abort():
            raise Abandoned()
    try:
        with _POOL_LOCK:
            if _POOL is not None and (_POOL.broken or _POOL.n != n):
                _POOL.close()
                _POOL = None
            if _POOL is None:
                _POOL = WorkerPool(n)
            _POOL.reopen()
            return _POOL
    except BaseException:
        _LEASE.release()
        raise


def release(pool: WorkerPool | None, limit: float = 60.0) -> None:
    """End a lease: the workers drop the render's scene. Threads still waiting on a worker
    must have been told to give up (their abort) first: they let go within POLL. The
    workers' last answers (batches the render gave up on) are awaited in the background,
    for at most `limit` seconds each: a worker that does not answer by then is killed."""
    _SETTLING.set()                 # from the start: a render leased meanwhile waits, not gives up
    if pool is None or pool.broken or not pool.settle(10 * POLL):
        if pool is not None:
            pool.broken = True
        _LEASE.release()
        _SETTLING.clear()
        return
    pool.unload()
    threading.Thread(target=_settle, args=(pool, limit), name="duality-settle", daemon=True).start()


def _settle(pool: WorkerPool, limit: float) -> None:
    try:
        for w in list(pool.workers):
            try:
                w.reply(w.sent, limit=lambda: limit)
            except WorkerError:
                pool._drop(w)
    finally:
        _LEASE.release()            # before the flag: a render waiting for it sees the lease free
        _SETTLING.clear()


@atexit.register
def shutdown() -> None:
    """Stop the workers (they would also stop on their own when this process exits)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is not None:
            _POOL.close()
            _POOL = None


def prestart(n: int, integrators=("pt", "bpt")) -> None:
    """Start the shared pool of n workers in the background, if none is running or
    starting: a caller that renders soon (the CLI before it opens the .blend, the engine
    before it exports the scene) finds them started and the kernels of `integrators`
    loaded (each worker loads them before it says it is ready, see serve; a pool that
    lease starts loads what its batches need as they come). A render that comes before they are
    ready renders in threads until they are (core.render's 'auto'). A pool that cannot
    start is the render's to report: the render tries again and says why."""
    global _PRESTARTING
    if n < 2 or not available() or pending(n):
        return

    def start():
        global _POOL, _PRESTARTING
        try:
            with _POOL_LOCK:
                if _POOL is None:       # another pool is lease's to replace (it may be in use)
                    try:
                        _POOL = WorkerPool(n, integrators)
                    except WorkerError:
                        pass
        finally:
            _PRESTARTING = 0
    _PRESTARTING = n
    threading.Thread(target=start, name="duality-prestart", daemon=True).start()


def run_alone(*msg):
    """One job in a worker of its own, started for it and stopped after it: for a library
    that must not share this process (the denoiser inside Blender, core.denoise)."""
    if not available():
        raise WorkerError("worker processes are not available here")
    w = _Worker()
    try:
        return w.call(*msg)
    finally:
        w.close()


def running(n: int) -> bool:
    """True when a pool of n live workers is already started (one that prestart began:
    with its kernels loaded)."""
    pool = _POOL
    return pool is not None and not pool.broken and pool.n == n


def pending(n: int) -> bool:
    """True when a pool of n workers is started or being started (prestart)."""
    return running(n) or _PRESTARTING == n


def available() -> bool:
    return os.name == "posix" and bool(sys.executable)


# ---- the worker's side -------------------------------------------------------------------

def serve(fd: int, warm=()) -> None:
    """The worker's loop. It ends, quietly (exit code 0), when the parent's end closes,
    also halfway through an answer (the parent ended, or gave up on this worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C is the parent's to answer
    conn = Connection(fd)
    try:
        from .prepared import PreparedScene
        from .render import render_batch_sums, warm_kernels
    except Exception as e:                  # noqa: BLE001 - reported to the parent
        _answer(conn, ("failed", f"{type(e).__name__}: {e}"))
        return
    # loaded while the parent still reads and exports the scene: a pool is running only
    # once its kernels are
    if not _answer(conn, ("ready", warm_kernels(warm))):
        return
    job = None
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        try:
            if msg[0] == "load":
                job = None                  # the last render's scene goes before the next is built
                scene, settings, plan, films = pickle.loads(msg[1])
                prep = PreparedScene(scene)
                _commit(prep)
                job = (prep, settings, plan, films)
                reply = ("ok",)
            elif msg[0] == "unload":
                job = None
                reply = ("ok",)
            elif msg[0] == "denoise":
                from .denoise import denoise_here
                reply = ("ok", denoise_here(*msg[1:]))
            else:
                prep, settings, plan, films = job
                accel = prep.accel
                counts0, seconds0 = dict(accel.counts), accel.seconds
                sums = render_batch_sums(prep, settings, plan, films, msg[1])
                rays = {k: accel.counts[k] - counts0[k] for k in counts0}
                reply = ("ok", sums, rays, accel.seconds - seconds0)
        except Exception as e:              # noqa: BLE001 - re-raised in the parent
            reply = ("error", _portable(e))
        if not _answer(conn, reply):
            return


def _answer(conn: Connection, reply) -> bool:
    """Send a reply; False when the parent's end is gone."""
    try:
        conn.send(reply)
        return True
    except (OSError, EOFError):             # BrokenPipeError, ConnectionResetError
        return False


def _commit(prep) -> None:
    """Have Embree build its scenes now (it builds them on the first query): the build
    belongs to the load, not to the first batch, whose time the parent measures."""
    import numpy as np
    o = np.zeros((1, 3), np.float32)
    d = np.array([[0.0, 0.0, 1.0]], np.float32)
    prep.accel.intersect(o, d)
    prep.accel.intersect_lights(o, d, np.ones(1, np.float32))


def _portable(e: Exception) -> Exception:
    """The exception itself if it pickles (a SceneError stays a SceneError), else a
    RuntimeError with its traceback."""
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:                       # noqa: BLE001
        return RuntimeError("".join(traceback.format_exception(e)))
