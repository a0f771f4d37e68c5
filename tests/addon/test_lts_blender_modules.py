"""The add-on's bpy tests again in Blender 4.2 LTS and 4.5 LTS, as the bpy modules from PyPI,
so the feature checks between 3.4 (the system binary, test_in_system_blender.py) and 5.0 (this
venv's bpy) run on real intermediate Blenders: the Principled sockets of 4.0+, the mesh
normals API of 4.1+ (no use_auto_smooth, corner_normals), extensions since 4.2, the light
units and soft falloff of 4.x.

Each version gets a venv of its own under .venv-bpy/ in the repo root (made once, then
reused; ~350 MB each), with this venv's versions of numpy, numba, llvmlite, embreex, OpenImageIO, pytest and
scipy, and the checkout on PYTHONPATH. Set DUALITY_SKIP_LTS=1 to skip (e.g. offline)."""
from __future__ import annotations

import importlib.metadata as metadata
import os
import re
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SUITES = ["test_register.py", "test_export.py", "test_render.py", "test_cycles_agreement.py", "test_viewport.py"]
VERSIONS = ["4.2.23", "4.5.17"]
SHARED = ["numpy", "numba", "llvmlite", "embreex", "OpenImageIO", "pytest", "scipy"]


def _venv(version):
    path = os.path.join(ROOT, ".venv-bpy", version)
    python = os.path.join(path, "bin", "python")
    marker = os.path.join(path, "duality-ready")
    pins = [f"bpy=={version}"] + [f"{p}=={metadata.version(p)}" for p in SHARED]
    if os.path.exists(marker) and open(marker).read().split() == pins:
        return python
    subprocess.run([sys.executable, "-m", "venv", "--clear", path], check=True, timeout=300)
    for retry in (False, True):
        # a second try downloads afresh: a ~300 MB wheel once arrived corrupted (pip: "do not
        # match the hashes") and installed fine a minute later
        r = subprocess.run([python, "-m", "pip", "install", "-q", "--disable-pip-version-check"]
                           + (["--no-cache-dir"] if retry else []) + pins,
                           capture_output=True, text=True, timeout=1200)
        if r.returncode == 0:
            break
    if r.returncode != 0:
        pytest.fail(f"could not install {' '.join(pins)} into {path} (set DUALITY_SKIP_LTS=1 "
                    f"to skip):\n{r.stderr[-3000:]}")
    with open(marker, "w") as f:
        f.write(" ".join(pins))
    return python


@pytest.mark.skipif(os.environ.get("DUALITY_SKIP_LTS") == "1", reason="DUALITY_SKIP_LTS=1")
@pytest.mark.parametrize("version", VERSIONS)
def test_addon_suites_in_lts_bpy_module(version, tmp_path):
    python = _venv(version)
    env = dict(os.environ, PYTHONPATH=ROOT, HOME=str(tmp_path),
               BLENDER_USER_CONFIG=str(tmp_path / "config"), BLENDER_USER_SCRIPTS=str(tmp_path / "scripts"))
    r = subprocess.run([python, "-c", "import bpy; print('BLENDER', bpy.app.version_string)"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0 and f"BLENDER {version[:3]}" in r.stdout, r.stdout + r.stderr
    r = subprocess.run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", ROOT]
                       + [os.path.join(HERE, s) for s in SUITES],
                       cwd=ROOT, capture_output=True, text=True, timeout=1200, env=env)
    out = r.stdout + r.stderr
    tail = "\n".join(out.splitlines()[-60:])
    assert r.returncode == 0 and " passed" in out, tail
    passed = int(re.findall(r"(\d+) passed", out)[-1])
    assert passed >= 40, tail          # the suites ran, rather than skipped
