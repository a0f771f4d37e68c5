"""The functions a Dask worker is sent: they are pickled by value (their code travels with
the task), so a worker whose Python cannot import the renderer says so instead of failing
to read the task, and a client that holds the renderer under another package name (the
add-on's vendored `<add-on>.core`) reaches the worker's renderer all the same: the
worker's own `core` (core.cluster_worker aliases the client's names onto it), or where it
has none, the client's files under the client's name (a local cluster of the add-on).
Standard library only; everything else is in core.cluster_worker."""

RESOURCE = "duality"            # the Dask resource of the workers that passed the probe


def _worker_module(prefix, packages):
    """core.cluster_worker: the worker's own `core` where it has one (a project installed
    for the cluster, its kernels compiled), else the client's files under the client's name
    where they are on this machine (the worker processes a Blender add-on starts). `packages`
    are the client's parent packages of its renderer with their folders, made here as bare
    packages (their own __init__ would import Blender)."""
    import importlib
    import os
    import sys
    import types
    started = sys.modules.get(prefix + ".cluster_worker")
    if started is not None:             # a local cluster's worker, started under the client's name
        return started
    try:
        return importlib.import_module("core.cluster_worker")
    except ImportError:
        if prefix == "core" or not all(os.path.isdir(p) for _, path in packages for p in path):
            raise
    for name, path in packages:
        if name not in sys.modules:
            module = types.ModuleType(name)
            module.__path__ = list(path)
            sys.modules[name] = module
    return importlib.import_module(prefix + ".cluster_worker")


def probe(prefix, packages):
    """On a worker: ("ok", its core version) or ("error", why it cannot render)."""
    try:
        worker = _worker_module(prefix, packages)
    except Exception as e:              # noqa: BLE001 - whatever it is, the client names it
        return "error", f"cannot import the Duality core ({type(e).__name__}: {e})"
    return "ok", worker.core_version()


async def grant(dask_worker=None):
    """On a worker that passed the probe: the resource chunks ask for, one per thread."""
    await dask_worker.set_resources(**{RESOURCE: float(dask_worker.state.nthreads)})


def chunk(prefix, packages, version, token, scene_blob, job_blob, index, first, stop):
    """On a worker: core.cluster_worker.render_chunk of the frame's scene and settings. What goes
    wrong comes back as a message (the client may not read the core's exception classes
    under the worker's names): a scene error, or another error with its type."""
    try:
        worker = _worker_module(prefix, packages)
        from importlib import import_module
        SceneError = import_module(worker.CORE + ".scene").SceneError
    except Exception as e:              # noqa: BLE001 - a worker that lost its core
        from distributed import get_worker
        return {"error": f"Dask worker {get_worker().address} cannot import the Duality core "
                         f"({type(e).__name__}: {e})", "scene_error": False}
    try:
        return worker.render_chunk(prefix, version, token, scene_blob, job_blob, index, first, stop)
    except SceneError as e:
        return {"error": str(e), "scene_error": not isinstance(e, worker.ClusterError)}
    except Exception as e:              # noqa: BLE001
        return {"error": f"{worker.worker_name()}: {type(e).__name__}: {e}", "scene_error": False}
