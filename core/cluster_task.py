"""The two functions a Dask worker is sent: they are pickled by value (their code travels
with the task), so a worker whose Python cannot import the renderer says so instead of
failing to read the task, and a client that holds the renderer under another package name
(the add-on's vendored `<add-on>.core`) reaches the worker's `core` all the same.
Standard library only; everything else is in core.cluster."""


def probe():
    """On a worker: ("ok", its core version) or ("error", why it cannot render)."""
    try:
        import core.cluster as cluster
    except Exception as e:              # noqa: BLE001 - whatever it is, the client names it
        return "error", f"cannot import the Duality core ({type(e).__name__}: {e})"
    return "ok", cluster.core_version()


def chunk(prefix, token, scene_blob, job_blob, index, first, stop):
    """On a worker: core.cluster.render_chunk of the frame's scene and settings. What goes
    wrong comes back as a message (the client may not read the core's exception classes
    under the worker's names): a scene error, or another error with its type."""
    try:
        import core.cluster as cluster
        from core.scene import SceneError
    except Exception as e:              # noqa: BLE001 - a worker that joined without the core
        from distributed import get_worker
        return {"error": f"Dask worker {get_worker().address} cannot import the Duality core "
                         f"({type(e).__name__}: {e})", "scene_error": False}
    try:
        return cluster.render_chunk(prefix, token, scene_blob, job_blob, index, first, stop)
    except SceneError as e:
        return {"error": str(e), "scene_error": not isinstance(e, cluster.ClusterError)}
    except Exception as e:              # noqa: BLE001
        return {"error": f"{cluster.worker_name()}: {type(e).__name__}: {e}", "scene_error": False}
