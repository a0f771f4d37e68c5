"""Where the add-on finds the renderer: the one place that names its package.

The zip vendors the renderer beside the add-on (duality/core/...), and the add-on imports it as
its own subpackage, `<add-on package>.core`: nothing named `core` goes on sys.path or into
sys.modules, where another add-on's `core` would shadow it or be shadowed by it. In the
repository (the CLI, the tests) there is no core/ beside the add-on and the renderer is the
top-level package `core`. The renderer's own modules import each other relatively, so they
work under either name.

    RenderSettings = core_import("render", "RenderSettings")
    Diffuse, Mix = core_import("scene", "Diffuse", "Mix")
"""
from __future__ import annotations

import importlib
import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
VENDORED = os.path.isfile(os.path.join(_HERE, "core", "render.py"))
PACKAGE = f"{__package__}.core" if VENDORED and __package__ else "core"


def core_module(name: str):
    """The renderer's module `name` ("render", "scene", ...)."""
    module = importlib.import_module(f"{PACKAGE}.{name}")
    _drop_mp_main_alias()
    return module


def core_import(name: str, *attrs):
    """Names from the renderer's module `name`: one name gives the object, several a tuple
    (as `from core.<name> import a, b` would bind them)."""
    module = core_module(name)
    values = tuple(getattr(module, a) for a in attrs)
    return values[0] if len(values) == 1 else values


def _drop_mp_main_alias() -> None:
    """The renderer imports multiprocessing (core.workers), whose first import aliases
    sys.modules['__mp_main__'] to the current __main__. While Blender runs a `--python` script,
    __main__ is that script's namespace, which Blender empties after the script (a module with
    no dict): Blender 3.4's addon_utils.disable_all then reads an attribute of every module at
    quit and crashes on that one. The alias serves only a spawned child, which sets its own."""
    main = sys.modules.get("__main__")
    if main is not None and sys.modules.get("__mp_main__") is main:
        del sys.modules["__mp_main__"]
