"""Duality: a bidirectional path tracer as a Blender render engine.

register() always succeeds, even when the core's native modules (numpy, embreex) are
missing: deps.ensure() (the packaging side) first makes the vendored core and bundled wheels
importable; whatever still fails is reported by the engine when asked to render, and the
Sampling panel says so. Blender >= 4.2 reads blender_manifest.toml; bl_info serves the
legacy add-on installer (3.4 - 4.1).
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
    # deps first: it puts the vendored core/ and the bundled wheels on sys.path (zip installs)
    try:
        from . import deps
    except ImportError:               # a source checkout without the packaging helper
        deps = None
    if deps is not None:
        deps.ensure()
    from . import engine, properties, ui
    properties.register()
    engine.register()
    ui.register()
    _registered = True
    problem = engine.dependency_problem()
    if problem:
        print(f"Duality: registered, but rendering is unavailable: {problem}")


def unregister():
    global _registered
    if not _registered:
        return
    from . import engine, properties, ui
    ui.unregister()
    engine.unregister()
    properties.unregister()
    _registered = False
