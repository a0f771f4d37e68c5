"""Duality: a bidirectional path tracer as a Blender render engine.

register() always succeeds, even when the core's native modules (numpy, numba, embreex) are
missing: deps.ensure() (the packaging side) first makes the bundled wheels importable;
whatever still fails is reported by the engine when asked to render, and the Sampling panel
says so. The renderer is imported through _core.py (in the zip, the add-on's own subpackage).
Blender >= 4.2 reads blender_manifest.toml; bl_info serves the legacy add-on installer
(3.4 - 4.1).
"""

bl_info = {
    "name": "Duality",
    "author": "Duality developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Properties > Render > Render Engine > Duality",
    "description": "Bidirectional path tracer (PT, LT, BPT with MIS) with per-technique render passes",
    "category": "Render",
}

_registered = False


def register():
    global _registered
    if _registered:
        return
    # deps first: it makes the bundled wheels importable (zip installs)
    try:
        from . import deps
    except ImportError:               # a source checkout without the packaging helper
        deps = None
    if deps is not None:
        deps.ensure(user_folder=_extension_folder())
    from . import engine, properties, ui, warmup
    done = []
    try:
        for part in (properties, engine, ui, warmup):
            part.register()
            done.append(part)
    except Exception:
        for part in reversed(done):   # leave nothing half-registered
            part.unregister()
        raise
    _registered = True
    problem = engine.dependency_problem()
    if problem:
        print(f"Duality: registered, but rendering is unavailable: {problem}")


def _extension_folder():
    """The extension's own writable folder (Blender >= 4.2 installs the zip as an extension),
    where the compiled kernels are cached; None for a legacy add-on or the bpy module's
    checkout, which use the user cache (core/cachedir.py)."""
    try:
        import bpy
        return bpy.utils.extension_path_user(__package__, create=True)
    except Exception:       # no such API (3.4), or not an extension (ValueError)
        return None


def unregister():
    """Undo everything register() and rendering did: classes, scene.duality, panels, the idle
    worker processes, the last render's record and the wheels' folders on sys.path."""
    global _registered
    if not _registered:
        return
    from . import engine, properties, ui, warmup
    warmup.unregister()
    ui.unregister()
    engine.unregister()
    properties.unregister()
    engine.release()
    try:
        from . import deps
        deps.forget()
    except ImportError:
        pass
    _registered = False
