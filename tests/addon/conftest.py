"""Shared fixtures for the add-on tests (Blender as the bpy module).

Nothing here is autouse, so test files that run the real Blender binary are unaffected.
Tests skip cleanly when bpy is not installed."""
from __future__ import annotations

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if ROOT not in sys.path:                 # `core` and `addon` are top-level packages of the repo
    sys.path.insert(0, ROOT)

try:
    import bpy  # noqa: F401
except ImportError:                      # pragma: no cover - depends on the environment
    bpy = None


@pytest.fixture(scope="session")
def duality():
    """The add-on, registered once for the session (tests may unregister / re-register it,
    but must leave it registered)."""
    if bpy is None:
        pytest.skip("bpy (Blender as a Python module) is not installed")
    import addon
    addon.register()
    yield addon
    # leave nothing registered at exit: the bpy 4.2 module segfaults at interpreter exit
    # while a Python RenderEngine is registered
    try:
        addon.unregister()
    except Exception:
        pass


@pytest.fixture
def scene(duality):
    """An empty factory scene rendering with Duality, tiny and quick by default."""
    from bpy_scenes import empty_scene
    return empty_scene()


@pytest.fixture(scope="session")
def blender_home(tmp_path_factory):
    """A user config of the system `blender` (skips without one) with the packaged add-on
    installed and enabled, shared by the modules that run that binary: its kernel cache
    (home/cache) is filled by the first render that needs it, so only one of them pays the
    cold compile (test_e2e_blender's compile test, which runs first, checks that one); the
    window test, in a pytest session of its own (the README's command), fills its own."""
    import test_e2e_blender as e2e        # skips the requesting test when there is no binary
    return e2e.installed_home(tmp_path_factory)
