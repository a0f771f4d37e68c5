"""The add-on's bpy tests again, inside the system's Blender binary (Debian 12: Blender 3.4),
so the feature checks for older APIs (calc_normals_split, use_auto_smooth, Principled socket
names, area lights in P / (4A), scene.node_tree compositing) run on a real older Blender,
and its Cycles' older Principled BSDF against the core's model of it.

The add-on is imported from this checkout (not from the packaged zip: that is the e2e
test's job); pytest and numpy come from this venv, which only works when Blender runs the
same Python minor version. Skipped when there is no `blender` or the versions differ."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SUITES = ["test_register.py", "test_export.py", "test_render.py", "test_warnings.py", "test_cycles_agreement.py",
          "test_principled_furnace.py", "test_viewport.py"]


def _blender_python(blender):
    r = subprocess.run([blender, "-b", "--factory-startup", "--python-expr",
                        "import sys; print('PYVER', '%d.%d' % sys.version_info[:2])"],
                       capture_output=True, text=True, timeout=120)
    for line in r.stdout.splitlines():
        if line.startswith("PYVER"):
            return line.split()[1]
    return None


def test_addon_suites_in_system_blender(tmp_path):
    blender = shutil.which("blender")
    if blender is None:
        pytest.skip("no `blender` binary on PATH")
    ours = "%d.%d" % sys.version_info[:2]
    theirs = _blender_python(blender)
    if theirs != ours:
        pytest.skip(f"{blender} runs Python {theirs}, this venv {ours}: cannot share pytest and numpy")
    site = sysconfig.get_paths()["purelib"]
    script = (
        "import sys\n"
        f"sys.path[:0] = [{site!r}]\n"
        "import pytest\n"
        f"sys.exit(pytest.main(['-q', '-p', 'no:cacheprovider', '--rootdir', {ROOT!r}] + {[os.path.join(HERE, s) for s in SUITES]!r}))\n")
    env = dict(os.environ, HOME=str(tmp_path), BLENDER_USER_CONFIG=str(tmp_path / "config"),
               BLENDER_USER_SCRIPTS=str(tmp_path / "scripts"), PYTHONPATH="")
    r = subprocess.run([blender, "-b", "--factory-startup", "--python-expr", script], cwd=ROOT,
                       capture_output=True, text=True, timeout=600, env=env)
    out = r.stdout + r.stderr
    tail = "\n".join(out.splitlines()[-60:])
    assert r.returncode == 0 and " passed" in out, tail
    import re
    passed = int(re.findall(r"(\d+) passed", out)[-1])
    assert passed >= 40, tail          # the suites ran, rather than skipped
