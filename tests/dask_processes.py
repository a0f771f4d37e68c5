"""A Dask scheduler and workers as processes of their own on this machine (`dask scheduler`,
`dask worker`, no nanny: killing a worker's process ends it), on a port of the caller's
choosing; stopped by process id."""
from __future__ import annotations

import os
import socket
import subprocess
import sys

DASK = os.path.join(os.path.dirname(sys.executable), "dask")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(*cmd, env=None):
    # outside the repository, without PYTHONPATH: the workers find the project as it is
    # installed, and nothing of the test's own path
    return subprocess.Popen(list(cmd), cwd="/", env=env or dict(os.environ, PYTHONPATH=""),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def start_cluster(n_workers: int):
    """(scheduler address, [scheduler process, worker processes...])."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_start(DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]
    for k in range(n_workers):
        procs.append(_start(DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--name", f"w{k + 1}",
                            "--no-dashboard", "--host", "127.0.0.1"))
    return address, procs


def stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
    for p in procs:
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            pass
