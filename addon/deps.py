"""Makes the renderer's native dependencies importable inside Blender, or says exactly why not.

Three ways an add-on can find numpy, embreex and OpenImageIO:
  * the `bpy` module in the project's venv, or any Python where they are installed: nothing to do;
  * Blender >= 4.2 installs the zip as an extension and pip-installs the wheels its manifest
    lists (embreex, OpenImageIO) into its own site-packages: nothing to do either;
  * Blender 3.4 (legacy add-on) installs no wheels, and Debian's Blender runs on the system
    Python, which has no numpy unless python3-numpy is installed: here we unpack the bundled
    wheels (`wheels/`, `fallback_wheels/` beside this file) into a private folder and put it on
    sys.path. A wheel is a zip of an installed package, so unpacking it is installing it.

Two more jobs: the zip vendors the renderer as core/ beside this file, which must be on
sys.path (the add-on imports `core`); and Debian's Blender links its own Embree 3, whose
symbols would capture embreex's calls (see _import_embreex).

Call ensure() first, before anything imports numpy, embreex or core.
Standard library only, and no bpy, so it runs before anything else of the add-on and in tests.
"""
from __future__ import annotations

import importlib
import os
import platform
import re
import shutil
import sys
import tempfile
import zipfile

# (import name, wheel distribution name, what it is for, needed to render): numpy first, the
# others import it. OpenImageIO only writes the core's own image files; inside Blender,
# Blender writes the render's files, so without it the add-on still renders.
REQUIRED = (
    ("numpy", "numpy", "arrays", True),
    ("embreex", "embreex", "Embree ray tracing", True),
    ("OpenImageIO", "openimageio", "the core's image files", False),
)

HERE = os.path.dirname(os.path.abspath(__file__))
_WHEEL_DIRS = ("wheels", "fallback_wheels")
_WHEEL_RE = re.compile(r"^(?P<dist>[^-]+)-(?P<ver>[^-]+)(-\d[^-]*)?-(?P<py>[^-]+)-(?P<abi>[^-]+)-(?P<plat>[^-]+)\.whl$")

# The last result of ensure(): None when the modules needed to render import, else the message
# for the user; WARNING names an optional module that does not import.
MESSAGE: str | None = None
WARNING: str | None = None


def python_tag() -> str:
    return f"cp{sys.version_info.major}{sys.version_info.minor}"


def wheel_matches(filename: str, tag: str | None = None) -> bool:
    """True when a wheel file fits this interpreter: CPython version and Linux x86-64
    (the only platform the zip bundles; elsewhere nothing is unpacked)."""
    m = _WHEEL_RE.match(os.path.basename(filename))
    if not m:
        return False
    tag = tag or python_tag()
    pys = m["py"].split(".")
    abis = m["abi"].split(".")
    plats = m["plat"].split(".")
    py_ok = tag in pys and (tag in abis or "abi3" in abis or "none" in abis) or "py3" in pys
    if "any" in plats:
        return py_ok
    host_ok = sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")
    plat_ok = any(p.startswith(("manylinux", "linux")) and p.endswith("x86_64") for p in plats)
    return py_ok and host_ok and plat_ok


def bundled_wheels(addon_dir: str = HERE) -> dict:
    """{distribution name: [wheel paths]} of the wheels shipped beside the add-on."""
    out: dict = {}
    for sub in _WHEEL_DIRS:
        d = os.path.join(addon_dir, sub)
        if not os.path.isdir(d):
            continue
        for name in sorted(os.listdir(d)):
            m = _WHEEL_RE.match(name)
            if m:
                out.setdefault(m["dist"].lower().replace("_", "-"), []).append(os.path.join(d, name))
    return out


def _vendor_roots(addon_dir: str) -> list:
    """Where unpacked wheels may live: inside the add-on (removed with it), else a user cache
    for a read-only system-wide install."""
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return [os.path.join(addon_dir, "_vendor"), os.path.join(cache, "duality", "vendor")]


def _unpack(wheel: str, addon_dir: str) -> str:
    """Unpack `wheel` once (a finished unpack is renamed into place, so a crash midway leaves
    nothing half-made) and return its folder."""
    stem = os.path.basename(wheel)[:-4]
    errors = []
    for root in _vendor_roots(addon_dir):
        target = os.path.join(root, python_tag(), stem)
        if os.path.isdir(target):
            return target
        try:
            os.makedirs(os.path.dirname(target), exist_ok=True)
            tmp = tempfile.mkdtemp(prefix=stem[:40] + ".", dir=os.path.dirname(target))
            try:
                with zipfile.ZipFile(wheel) as z:
                    z.extractall(tmp)
                os.rename(tmp, target)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                if os.path.isdir(target):    # another Blender unpacked it at the same time
                    return target
                raise
            return target
        except (OSError, zipfile.BadZipFile) as e:
            errors.append(f"{root}: {e}")
    raise OSError("cannot unpack " + os.path.basename(wheel) + ": " + "; ".join(errors))


def _foreign_embree() -> bool:
    """True when another Embree's symbols are in the process's global scope: Debian's Blender
    links libembree3, and embreex's modules would then bind their rtc* calls to Embree 3
    instead of their own Embree 4 (same names, different ABI) and crash in rtcCommitScene."""
    if not sys.platform.startswith("linux") or not hasattr(os, "RTLD_DEEPBIND"):
        return False
    try:
        import ctypes
        return hasattr(ctypes.CDLL(None), "rtcNewDevice")
    except Exception:
        return False


def _import_embreex() -> None:
    """Import embreex and its native modules; with a foreign Embree loaded, with RTLD_DEEPBIND so
    they resolve symbols in their own libraries (the wheel's libembree4) first. numpy is imported
    before, normally: deep-binding it would mix allocators with Blender's jemalloc."""
    import embreex
    folder = os.path.dirname(embreex.__file__)
    natives = sorted(f"embreex.{n.split('.')[0]}" for n in os.listdir(folder) if n.endswith(".so"))
    if not _foreign_embree():
        for m in natives:
            importlib.import_module(m)
        return
    old = sys.getdlopenflags()
    sys.setdlopenflags(os.RTLD_NOW | os.RTLD_DEEPBIND)
    try:
        for m in natives:
            importlib.import_module(m)
    finally:
        sys.setdlopenflags(old)


def _try_import(name: str):
    try:
        if name == "embreex":
            _import_embreex()
        else:
            importlib.import_module(name)
        return None
    except Exception as e:          # a broken native library raises ImportError or OSError
        return f"{type(e).__name__}: {e}"


def _core_on_path(addon_dir: str) -> None:
    """The zip vendors the renderer as core/ beside this file; the add-on imports it as `core`."""
    # core/ is a namespace package (no __init__.py): look for a module of it.
    if os.path.isfile(os.path.join(addon_dir, "core", "render.py")) and addon_dir not in sys.path:
        sys.path.insert(0, addon_dir)


def _provide(module: str, dist: str, purpose: str, wheels: dict, addon_dir: str) -> str | None:
    """Import `module`, unpacking its bundled wheel first when it is not installed; None on
    success, else why not."""
    err = _try_import(module)
    if err is None:
        return None
    fits = [w for w in wheels.get(dist, []) if wheel_matches(w)]
    if not fits:
        have = sorted({_WHEEL_RE.match(os.path.basename(w))["py"] for w in wheels.get(dist, [])})
        why = (f"the zip bundles {dist} only for {', '.join(have)}, and this Blender runs Python "
               f"{sys.version_info.major}.{sys.version_info.minor} on {sys.platform}/{platform.machine()}"
               if have else "the add-on bundles no wheel for it")
        return f"{module} ({purpose}) is missing: {err}; {why}"
    try:
        path = _unpack(fits[0], addon_dir)
    except OSError as e:
        return f"{module} ({purpose}) is missing and {e}"
    if path not in sys.path:
        sys.path.insert(0, path)
    importlib.invalidate_caches()
    err = _try_import(module)
    if err is not None:
        return f"{module} ({purpose}) from the bundled {os.path.basename(fits[0])} does not load: {err}"
    return None


def ensure(addon_dir: str = HERE) -> str | None:
    """Make numpy, embreex and OpenImageIO (and the vendored core) importable. Returns None
    when the modules needed to render import, else one message naming each missing module and
    why (MESSAGE; an optional one goes to WARNING). Never raises."""
    global MESSAGE, WARNING
    try:
        _core_on_path(addon_dir)
        wheels = bundled_wheels(addon_dir)
        needed, optional = [], []
        for module, dist, purpose, required in REQUIRED:
            problem = _provide(module, dist, purpose, wheels, addon_dir)
            if problem:
                (needed if required else optional).append(problem)
        MESSAGE = ("Duality cannot render: " + "; ".join(needed) + ".") if needed else None
        WARNING = ("Duality: " + "; ".join(optional) + ".") if optional else None
    except Exception as e:              # the add-on must still enable and say what went wrong
        MESSAGE = f"Duality cannot render: checking its dependencies failed: {type(e).__name__}: {e}."
    return MESSAGE
