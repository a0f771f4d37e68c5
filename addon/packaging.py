"""`duality package`: one zip that Blender >= 4.2 installs as an extension and Blender 3.4
installs as a legacy add-on.

Layout (one top-level folder, which both accept: a legacy install unpacks the folder into
scripts/addons/, and 4.2+ finds the manifest in a single sub-folder and strips the folder):

    duality/__init__.py ...          the add-on (addon/ without the CLI and this packager)
    duality/core/...                 the renderer, which the add-on imports as its own
                                     subpackage (duality.core, see _core.py): nothing named
                                     `core` goes on sys.path, where other add-ons' would clash
    duality/LICENSE                  the GPL-3.0 text (the manifest's licence)
    duality/blender_manifest.toml    generated here, version from pyproject.toml
    duality/wheels/*.whl             embreex, numba, llvmlite, OpenImageIO, and pyoidn with
                                     cffi and pycparser (the denoiser): listed in the
                                     manifest, so 4.2+ installs them; 3.4 gets them unpacked
                                     by deps.ensure
    duality/cluster_wheels/*.whl     dask.distributed and its dependencies (CLUSTER), not
                                     listed either: unpacked by deps.provide_cluster for a
                                     render on a Dask cluster, where Blender's Python lacks them
    duality/fallback_wheels/*.whl    numpy, deliberately not listed: official Blender builds
                                     bring their own numpy, and an extension's wheels go before
                                     Blender's site-packages on sys.path, so a listed numpy would
                                     replace Blender's. deps.ensure unpacks it only when
                                     `import numpy` fails (Debian's Blender on the system Python).

Wheels are downloaded at package time with pip (cached), never committed.
"""
from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import zipfile

try:
    import tomllib
except ImportError:                      # Python < 3.11: only the version lookup needs it
    tomllib = None

from . import deps

ADDON_DIR = os.path.dirname(os.path.abspath(__file__))
REPO_DIR = os.path.dirname(ADDON_DIR)
CORE_DIR = os.path.join(REPO_DIR, "core")
LICENSE = os.path.join(REPO_DIR, "LICENSE")

PACKAGE = "duality"                      # the folder in the zip = the legacy module name = id

# Pinned, tested together with bpy 5.0.1 (numpy < 2); OpenImageIO 3.0.x is the newest line
# whose wheels don't require numpy >= 2. numba 0.68 (with its llvmlite 0.50) takes numpy 1.22
# to 2.5: the bundled numpy, Debian 12's python3-numpy (1.24) should Blender 3.4 import that
# one instead, and the numpy of Blender 4.2-5.0 builds.
NUMBA = {"numba": "0.68.1", "llvmlite": "0.50.0"}
# the denoiser: pyoidn (Open Image Denoise with its CPU device, ~88 MB) calls it through cffi
OIDN = {"pyoidn": "2.5.1.0", "cffi": "2.1.1", "pycparser": "3.12"}
# rendering on a Dask cluster (Performance > Dask Scheduler): dask.distributed and what it
# imports. Not in the manifest: deps.provide_cluster unpacks those Blender's Python lacks
# when a render asks for a cluster, behind Blender's own packages on sys.path
CLUSTER = {"dask": "2026.8.0", "distributed": "2026.8.0", "cloudpickle": "3.1.3", "toolz": "1.2.0",
           "msgpack": "1.2.4", "psutil": "7.2.2", "tornado": "6.6.2", "tblib": "3.2.2",
           "sortedcontainers": "2.4.0", "zict": "3.0.0", "partd": "1.4.2", "fsspec": "2026.9.0",
           "locket": "1.0.0", "pyyaml": "6.0.5", "click": "8.5.1", "jinja2": "3.1.6", "markupsafe": "3.0.4",
           "packaging": "26.4", "importlib_metadata": "10.2.0", "lazy_importer": "0.1.0",
           "zipp": "4.1.2"}
WHEELS = {
    "3.11": {"embreex": "4.4.0.post1", "openimageio": "3.0.21.0", "numpy": "1.26.4", **NUMBA, **OIDN, **CLUSTER},
    # Debian 13's Blender runs on Python 3.13; numpy 1.26 has no cp313 wheels.
    "3.13": {"embreex": "4.4.0.post1", "openimageio": "3.0.21.0", "numpy": "2.3.5", **NUMBA, **OIDN, **CLUSTER},
}
FALLBACK = {"numpy"}                     # bundled but not in the manifest (see above)
PLATFORMS = ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64",
             "manylinux2014_x86_64")

# Files of addon/ that are tools of this repository, not parts of the add-on.
ADDON_EXCLUDE = {"cli.py", "packaging.py", "blender_manifest.toml"}

TAGLINE = "Bidirectional path tracer with per-technique render passes"


# Packages of the repository that the add-on must not import by their top-level names.
TOP_LEVEL = ("addon", "core")


class PackageError(Exception):
    """A packaging problem with a message for the user (no traceback)."""


def _log(msg: str) -> None:
    print(f"duality package: {msg}", file=sys.stderr)


def project_version() -> str:
    """The version in pyproject.toml: the one source for the manifest and the zip's name."""
    path = os.path.join(REPO_DIR, "pyproject.toml")
    if tomllib is not None and os.path.isfile(path):
        with open(path, "rb") as f:
            version = tomllib.load(f).get("project", {}).get("version")
        if version:
            return str(version)
    try:
        from importlib.metadata import version as dist_version
        return dist_version("duality")
    except Exception:
        raise PackageError(f"cannot find the project version (no {path})")


def bl_info_of(init_path: str) -> dict | None:
    """bl_info of addon/__init__.py, read without importing it (it imports bpy)."""
    try:
        tree = ast.parse(open(init_path, encoding="utf-8").read(), init_path)
    except (OSError, SyntaxError) as e:
        raise PackageError(f"cannot read {init_path}: {e}")
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "bl_info" for t in node.targets):
            try:
                return ast.literal_eval(node.value)
            except ValueError:
                raise PackageError(f"{init_path}: bl_info must be a literal dict")
    return None


def _absolute_addon_imports(path: str) -> list:
    """`import addon...` / `from addon...` lines: they work in the repository but not in the
    zip, where the package is `duality` (3.4) or `bl_ext.<repo>.duality` (4.2+); and
    `import core...` lines: in the zip the renderer is the add-on's subpackage (see _core.py)."""
    try:
        tree = ast.parse(open(path, encoding="utf-8").read(), path)
    except SyntaxError as e:
        raise PackageError(f"{path} does not parse: {e}")
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] in TOP_LEVEL:
            bad.append(node.lineno)
        elif isinstance(node, ast.Import) and any(a.name.split(".")[0] in TOP_LEVEL for a in node.names):
            bad.append(node.lineno)
    return bad


def _source_files(root: str, exclude_top: set = frozenset()) -> list:
    """(path, path relative to root) of the files to ship: no caches, no unpacked wheels."""
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d not in ("__pycache__", "_vendor", "wheels", "fallback_wheels",
                                                               "cluster_wheels") and not d.startswith("."))
        for name in sorted(filenames):
            rel = os.path.relpath(os.path.join(dirpath, name), root)
            if name.endswith((".pyc", ".pyo")) or name.startswith(".") or rel in exclude_top:
                continue
            out.append((os.path.join(dirpath, name), rel.replace(os.sep, "/")))
    return out


def default_cache() -> str:
    return os.path.join(deps.cachedir.user_cache(), "duality", "wheels")


def _find_cached(cache: str, dist: str, version: str, tag: str) -> str | None:
    if not os.path.isdir(cache):
        return None
    for name in sorted(os.listdir(cache)):
        m = deps._WHEEL_RE.match(name)
        if (m and m["dist"].lower() == dist and m["ver"] == version
                and deps.wheel_matches(name, tag)):
            return os.path.join(cache, name)
    return None


def fetch_wheels(blender_python: str, cache: str | None = None, offline: bool = False) -> dict:
    """{dist: wheel path} for the target Python, from the cache or downloaded by pip."""
    if blender_python not in WHEELS:
        raise PackageError(f"--blender-python must be one of {', '.join(WHEELS)}, got {blender_python!r}")
    cache = cache or default_cache()
    tag = "cp" + blender_python.replace(".", "")
    out, missing = {}, []
    for dist, version in WHEELS[blender_python].items():
        hit = _find_cached(cache, dist, version, tag)
        if hit:
            out[dist] = hit
        else:
            missing.append(f"{dist}=={version}")
    if missing:
        if offline:
            raise PackageError(f"--offline, and the wheel cache {cache} lacks {', '.join(missing)}")
        os.makedirs(cache, exist_ok=True)
        _log(f"downloading {', '.join(missing)} for Python {blender_python} into {cache}")
        cmd = [sys.executable, "-m", "pip", "download", "--disable-pip-version-check", "--quiet",
               "--only-binary=:all:", "--no-deps", "--python-version", blender_python,
               "--implementation", "cp", "--abi", tag, "-d", cache]
        for p in PLATFORMS:
            cmd += ["--platform", p]
        try:
            r = subprocess.run(cmd + missing, capture_output=True, text=True)
        except OSError as e:
            raise PackageError(f"cannot run pip ({sys.executable} -m pip): {e}")
        if r.returncode != 0:
            lines = [l for l in (r.stderr + r.stdout).splitlines() if l.strip() and "is ignored" not in l]
            raise PackageError("pip could not download the wheels " + ", ".join(missing) + ":\n  "
                               + "\n  ".join(lines[-8:]))
        for dist, version in WHEELS[blender_python].items():
            hit = _find_cached(cache, dist, version, tag)
            if not hit:
                raise PackageError(f"pip finished, but no {dist} {version} wheel for {tag} manylinux "
                                   f"x86-64 is in {cache}")
            out[dist] = hit
    return out


def _folder(dist: str) -> str:
    """The zip's folder for a bundled wheel (see the module docstring)."""
    return "fallback_wheels" if dist in FALLBACK else "cluster_wheels" if dist in CLUSTER else "wheels"


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def manifest(version: str, wheel_paths: list) -> str:
    """blender_manifest.toml for Blender >= 4.2 (schema 1.0.0). 3.4 ignores it and reads bl_info."""
    wheels = "".join(f"  {_toml_str(p)},\n" for p in wheel_paths)
    return (
        'schema_version = "1.0.0"\n'
        f'id = "{PACKAGE}"\n'
        f"version = {_toml_str(version)}\n"
        'name = "Duality"\n'
        f"tagline = {_toml_str(TAGLINE)}\n"
        'maintainer = "Duality developers"\n'
        'type = "add-on"\n'
        'tags = ["Render"]\n'
        'blender_version_min = "4.2.0"\n'
        'license = ["SPDX:GPL-3.0-or-later"]\n'
        'platforms = ["linux-x64"]\n'
        f"wheels = [\n{wheels}]\n"
        "\n[permissions]\n"
        # deps.ensure unpacks wheels only when Blender has not provided a module (numpy on
        # Debian); the compiled kernels' cache is the extension's own user folder.
        'files = "Unpack wheels when Blender has no numpy; cache compiled kernels"\n'
    )


def build(output_dir: str = "dist", blender_python: str = "3.11", cache: str | None = None,
          offline: bool = False) -> str:
    """Write the zip and return its path."""
    init = os.path.join(ADDON_DIR, "__init__.py")
    if not os.path.isfile(init):
        raise PackageError(f"{init} is missing: there is no add-on to package yet")
    if not os.path.isfile(os.path.join(CORE_DIR, "render.py")):
        raise PackageError(f"{CORE_DIR} is missing: the zip must carry the renderer")
    if not os.path.isfile(LICENSE):
        raise PackageError(f"{LICENSE} is missing: the zip must carry the licence its manifest names")
    info = bl_info_of(init)
    if info is None:
        raise PackageError(f"{init} has no bl_info: Blender 3.4 would not list the add-on")
    version = project_version()
    bl_version = ".".join(str(v) for v in info.get("version", ()))
    if bl_version and bl_version != version:
        _log(f"warning: bl_info version {bl_version} differs from pyproject version {version}")

    addon_files = _source_files(ADDON_DIR, ADDON_EXCLUDE)
    bad = {rel: lines for path, rel in addon_files if rel.endswith(".py")
           for lines in [_absolute_addon_imports(path)] if lines}
    if bad:
        where = ", ".join(f"addon/{rel} line {','.join(map(str, l))}" for rel, l in sorted(bad.items()))
        raise PackageError(f"absolute 'addon' or 'core' imports break inside the zip (use relative imports, "
                           f"and _core.core_import for the renderer): {where}")

    wheels = fetch_wheels(blender_python, cache, offline)
    listed = [f"./wheels/{os.path.basename(p)}" for d, p in sorted(wheels.items()) if _folder(d) == "wheels"]

    os.makedirs(output_dir, exist_ok=True)
    tag = "py" + blender_python.replace(".", "")
    out = os.path.join(output_dir, f"{PACKAGE}-{version}-{tag}-linux_x64.zip")
    tmp = out + ".part"
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for path, rel in addon_files:
                z.write(path, f"{PACKAGE}/{rel}")
            for path, rel in _source_files(CORE_DIR):
                z.write(path, f"{PACKAGE}/core/{rel}")
            z.write(LICENSE, f"{PACKAGE}/LICENSE")
            z.writestr(f"{PACKAGE}/blender_manifest.toml", manifest(version, listed))
            for dist, path in sorted(wheels.items()):
                sub = _folder(dist)
                # Wheels are zips already: store them, don't compress twice.
                z.write(path, f"{PACKAGE}/{sub}/{os.path.basename(path)}", zipfile.ZIP_STORED)
        os.replace(tmp, out)
    except OSError as e:
        raise PackageError(f"cannot write {out}: {e}")
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return out
