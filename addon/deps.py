"""Makes the renderer's native dependencies importable inside Blender, or says exactly why not.

Three ways an add-on can find numpy, numba (with llvmlite), embreex and OpenImageIO:
  * the `bpy` module in the project's venv, or any Python where they are installed: nothing to do;
  * Blender >= 4.2 installs the zip as an extension and pip-installs the wheels its manifest
    lists (embreex, llvmlite, numba, OpenImageIO) into its own site-packages: nothing to do either;
  * Blender 3.4 (legacy add-on) installs no wheels, and Debian's Blender runs on the system
    Python, which has no numpy unless python3-numpy is installed: here we unpack the bundled
    wheels (`wheels/`, `fallback_wheels/` beside this file) into a private folder and put it on
    sys.path. A wheel is a zip of an installed package, so unpacking it is installing it.

The unpacked folders are trusted only as far as they are checked: each one holds a manifest
of the files unpacked into it with their sha256, size and modification time, and is verified
against it before it goes on sys.path (a changed, missing or added file: it is unpacked
again; the contents are hashed just after unpacking, their sizes and times compared at each
start, which stays under a tenth of the time); and a folder that another
user could write into is never used (the rule of core/cachedir.py, which the compiled
kernels' cache follows too: ensure() names that folder in NUMBA_CACHE_DIR before numba is
first imported).

One more job: Debian's Blender links its own Embree 3, whose symbols would capture embreex's
calls (see _import_embreex). (The vendored renderer needs nothing: the add-on imports it as its
own subpackage, see _core.py.)

Call ensure() first, before anything imports numpy, numba, embreex or core.
Standard library only, and no bpy, so it runs before anything else of the add-on and in tests.
"""
from __future__ import annotations

import atexit
import hashlib
import importlib
import importlib.util
import json
import os
import platform
import re
import shutil
import stat
import sys
import tempfile
import zipfile

# (import name, wheel distribution name, what it is for, needed to render): numpy first, the
# others import it; llvmlite before numba, which imports it. OpenImageIO only writes the core's
# own image files; inside Blender, Blender writes the render's files, so without it the add-on
# still renders.
REQUIRED = (
    ("numpy", "numpy", "arrays", True),
    ("embreex", "embreex", "Embree ray tracing", True),
    ("llvmlite", "llvmlite", "the compiler numba uses", True),
    ("numba", "numba", "the renderer's compiled kernels", True),
    ("OpenImageIO", "openimageio", "the core's image files", False),
    # the denoiser (Render > Sampling > Denoise): pyoidn calls Open Image Denoise through
    # cffi, which parses its declarations with pycparser
    ("pycparser", "pycparser", "the C parser cffi uses", False),
    ("cffi", "cffi", "the C calls of the denoiser", False),
    ("pyoidn", "pyoidn", "denoising (Open Image Denoise)", False),
)

HERE = os.path.dirname(os.path.abspath(__file__))


def _load_cachedir():
    """core/cachedir.py (standard library only) by its path, as this module must work before
    the renderer's package can be imported: in the zip the renderer is beside the add-on
    (core/), in the repository beside addon/."""
    import importlib.util
    for path in (os.path.join(HERE, "core", "cachedir.py"),
                 os.path.join(os.path.dirname(HERE), "core", "cachedir.py")):
        if os.path.isfile(path):
            spec = importlib.util.spec_from_file_location("_duality_cachedir", path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module
    raise ImportError(f"core/cachedir.py is neither in {HERE} nor beside it")


cachedir = _load_cachedir()

_WHEEL_DIRS = ("wheels", "fallback_wheels", "cluster_wheels")
_WHEEL_RE = re.compile(r"^(?P<dist>[^-]+)-(?P<ver>[^-]+)(-\d[^-]*)?-(?P<py>[^-]+)-(?P<abi>[^-]+)-(?P<plat>[^-]+)\.whl$")

# The last result of ensure(): None when the modules needed to render import, else the message
# for the user; WARNING names an optional module that does not import.
MESSAGE: str | None = None
WARNING: str | None = None
ADDED_PATHS: list = []      # the unpacked folders ensure() put on sys.path (forget() takes them off)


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
    # a stable-ABI wheel (abi3) of CPython 3.X serves every CPython from 3.X on
    stable = "abi3" in abis and any(p.startswith("cp3") and p[3:].isdigit() and int(p[3:]) <= int(tag[3:] or 0)
                                    for p in pys)
    py_ok = tag in pys and (tag in abis or "abi3" in abis or "none" in abis) or "py3" in pys or stable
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
    for a read-only system-wide install (the last resort, a private temporary folder, is
    _session_root)."""
    return [os.path.join(addon_dir, "_vendor"), os.path.join(cachedir.user_cache(), "duality", "vendor")]


MANIFEST = ".duality-manifest.json"     # inside each unpacked folder: {"wheel", "files": {path: [sha256, size, mtime_ns]}}
_SESSION_ROOT: list = []                # the private temporary root, once made


def _session_root() -> str:
    """A folder of this process only (mkdtemp: mode 0700), removed at exit: used when neither
    the add-on's folder nor the user cache may be used. Unpacks again in every session."""
    if not _SESSION_ROOT:
        root = tempfile.mkdtemp(prefix="duality-vendor-")
        atexit.register(shutil.rmtree, root, True)
        _SESSION_ROOT.append(root)
    return _SESSION_ROOT[0]


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _listing(folder: str) -> tuple:
    """({regular file relative to folder: [size, mtime_ns]}, anything else: symbolic links,
    devices, pipes), from one lstat per entry (os.scandir gives it with the listing)."""
    files, other = {}, []
    stack = [("", folder)]
    while stack:
        rel, path = stack.pop()
        with os.scandir(path) as entries:
            for e in entries:
                st = e.stat(follow_symlinks=False)
                if stat.S_ISDIR(st.st_mode):
                    stack.append((rel + e.name + "/", e.path))
                elif stat.S_ISREG(st.st_mode):
                    files[rel + e.name] = [st.st_size, st.st_mtime_ns]
                else:
                    other.append(rel + e.name)
    files.pop(MANIFEST, None)
    return files, sorted(other)


def _write_manifest(folder: str, wheel: str) -> None:
    files, _ = _listing(folder)
    doc = {"wheel": os.path.basename(wheel),
           "files": {f: [_sha256(os.path.join(folder, f))] + stamp for f, stamp in sorted(files.items())}}
    with open(os.path.join(folder, MANIFEST), "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=0, sort_keys=True)


def _changed(folder: str, rel: str, entry, stamp: list, thorough: bool) -> bool:
    """Whether file `rel` (its size and modification time: stamp) differs from its manifest
    entry: its sha256 when `thorough` (or the entry has nothing else), else its size and
    modification time, which every write changes (reading 3000 files' bytes at each Blender
    start took half a second)."""
    digest = entry if isinstance(entry, str) else entry[0]
    if thorough or isinstance(entry, str):
        return _sha256(os.path.join(folder, rel)) != digest
    return stamp != list(entry[1:])


def verify(folder: str, wheel: str, thorough: bool = False) -> str | None:
    """None when `folder` holds exactly what was unpacked from `wheel` (its manifest: every
    file, with its sha256, size and modification time, and nothing else); else what
    differs. The contents are hashed when `thorough` (just after unpacking), else each
    file's size and modification time are compared."""
    if os.path.islink(folder):
        return "it is a symbolic link"
    try:
        with open(os.path.join(folder, MANIFEST), encoding="utf-8") as f:
            doc = json.load(f)
        expected = doc["files"]
        if doc.get("wheel") != os.path.basename(wheel) or not isinstance(expected, dict):
            return "its manifest is for another wheel"
    except (OSError, ValueError, KeyError, TypeError):
        return "it has no readable manifest"
    files, other = _listing(folder)
    if other:
        return f"symbolic links or special files that were not unpacked: {', '.join(other[:3])}"
    extra = sorted(set(files) - set(expected))
    missing = sorted(set(expected) - set(files))
    if extra or missing:
        return "; ".join(part for part in (
            f"{len(extra)} file(s) that were not unpacked ({', '.join(extra[:3])})" if extra else "",
            f"{len(missing)} missing file(s) ({', '.join(missing[:3])})" if missing else "") if part)
    changed = sorted(f for f, stamp in files.items() if _changed(folder, f, expected[f], stamp, thorough))
    if changed:
        return f"{len(changed)} changed file(s) ({', '.join(changed[:3])})"
    return None


def _extract(wheel: str, folder: str, target: str) -> None:
    """Unpack `wheel` into folder/target: extract, compile its Python files (so that importing
    them writes nothing more into the folder), write the manifest, then rename into place, so
    a crash midway leaves nothing half-made."""
    import compileall
    stem = os.path.basename(target)
    tmp = tempfile.mkdtemp(prefix=stem[:40] + ".", dir=folder)
    try:
        with zipfile.ZipFile(wheel) as z:
            z.extractall(tmp)
        compileall.compile_dir(tmp, quiet=2, workers=1)
        _write_manifest(tmp, wheel)
        os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if not os.path.isdir(target):
            raise                           # else another Blender unpacked it at the same time


def _discard(target: str) -> None:
    """Move a folder that failed verification out of the way (renamed first: another process
    may be reading it), then remove it."""
    if os.path.islink(target):
        os.remove(target)
        return
    aside = tempfile.mkdtemp(prefix=".discard.", dir=os.path.dirname(target))
    os.rename(target, os.path.join(aside, "old"))
    shutil.rmtree(aside, ignore_errors=True)


def _unpack(wheel: str, addon_dir: str) -> str:
    """The folder holding `wheel` unpacked and verified: an earlier unpack that still matches
    its manifest, else a new one; in the first root that only this user can write to."""
    stem = os.path.basename(wheel)[:-4]
    errors = []
    for root in _vendor_roots(addon_dir) + [None]:
        try:
            root = root or _session_root()
            folder = cachedir.private_folder(root, python_tag())
            target = os.path.join(folder, stem)
            if os.path.lexists(target):
                problem = verify(target, wheel)
                if problem is None:
                    return target
                print(f"Duality: {target} does not hold what was unpacked there ({problem}); unpacking again")
                _discard(target)
            _extract(wheel, folder, target)
            problem = verify(target, wheel, thorough=True)
            if problem is not None:
                raise OSError(f"{target} does not match what was just unpacked: {problem}")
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


def _restore_path(module: str) -> None:
    """A module imported from an unpacked folder earlier in this process (the add-on was
    disabled, and forget() took the folder off sys.path): put the folder back, as worker
    processes start from this process's sys.path."""
    path = getattr(sys.modules.get(module), "__file__", None)
    if not path:
        return
    folder = os.path.dirname(os.path.dirname(os.path.abspath(path)))     # .../<folder>/<package>/__init__.py
    if os.path.isfile(os.path.join(folder, MANIFEST)) and folder not in sys.path:
        sys.path.insert(0, folder)
        ADDED_PATHS.append(folder)


def _provide(module: str, dist: str, purpose: str, wheels: dict, addon_dir: str) -> str | None:
    """Import `module`, unpacking its bundled wheel first when it is not installed; None on
    success, else why not."""
    err = _try_import(module)
    if err is None:
        _restore_path(module)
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
        ADDED_PATHS.append(path)
    importlib.invalidate_caches()
    err = _try_import(module)
    if err is not None:
        return f"{module} ({purpose}) from the bundled {os.path.basename(fits[0])} does not load: {err}"
    return None


def ensure(addon_dir: str = HERE, user_folder: str | None = None) -> str | None:
    """Make numpy, embreex, numba and OpenImageIO importable, the compiled kernels' cache
    first named (in `user_folder`, an extension's own folder, else the user cache; see
    core/cachedir.py). Returns None when the modules needed to render import, else one
    message naming each missing module and why (MESSAGE; an optional one goes to WARNING).
    Never raises."""
    global MESSAGE, WARNING
    try:
        cachedir.configure(user_folder)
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


# (import name, wheel distribution name) of dask.distributed and what it imports, the
# wheels the zip bundles in cluster_wheels/ (addon/packaging.py CLUSTER)
CLUSTER = (
    ("zipp", "zipp"), ("lazy_importer", "lazy-importer"), ("importlib_metadata", "importlib-metadata"), ("packaging", "packaging"),
    ("yaml", "pyyaml"), ("markupsafe", "markupsafe"), ("jinja2", "jinja2"), ("click", "click"),
    ("locket", "locket"), ("fsspec", "fsspec"), ("toolz", "toolz"), ("partd", "partd"),
    ("cloudpickle", "cloudpickle"), ("msgpack", "msgpack"), ("psutil", "psutil"), ("tornado", "tornado"),
    ("tblib", "tblib"), ("sortedcontainers", "sortedcontainers"), ("zict", "zict"),
    ("dask", "dask"), ("distributed", "distributed"),
)


def provide_cluster(addon_dir: str = HERE) -> str | None:
    """Make dask.distributed importable for a render on a Dask cluster: each module Blender's
    Python lacks is unpacked from the bundled wheel and put at the end of sys.path (a module
    Blender has is never replaced). None on success, else why not. Never raises."""
    if _try_import("distributed") is None:
        return None
    try:
        wheels = bundled_wheels(addon_dir)
        for module, dist in CLUSTER:
            if importlib.util.find_spec(module) is not None:
                continue
            fits = [w for w in wheels.get(dist, []) if wheel_matches(w)]
            if not fits:
                return (f"rendering on a Dask cluster needs the Python module {module}, which this "
                        f"Blender's Python lacks and the add-on does not bundle for it")
            path = _unpack(fits[0], addon_dir)
            if path not in sys.path:
                sys.path.append(path)
                ADDED_PATHS.append(path)
        importlib.invalidate_caches()
    except (OSError, ValueError, ImportError) as e:
        return f"rendering on a Dask cluster: unpacking its modules failed: {e}"
    err = _try_import("distributed")
    return None if err is None else f"rendering on a Dask cluster: dask.distributed does not load: {err}"


def forget() -> None:
    """Take the unpacked folders off sys.path again (the add-on is disabled). Modules already
    imported from them stay: a native library cannot be unloaded."""
    while ADDED_PATHS:
        path = ADDED_PATHS.pop()
        if path in sys.path:
            sys.path.remove(path)
