"""Where the compiled kernels are cached (core/cachedir.py), in a fresh Python each time, since
numba reads NUMBA_CACHE_DIR once: the user cache's duality/numba, private; when no HOME can
be used (missing, not makeable, open to other users) a private temporary folder for the
session, said in one line, never a crash; and without numba an ImportError naming it."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Compiles one kernel in a fresh process and reports where numba keeps it.
PROBE = """
import json, os, sys, tempfile
import numpy as np
from core import kernels
tri = np.empty(2, np.intp)
kernels.hit_triangles(np.array([3, 9], np.int32), np.array([1, -1], np.int32), np.array([0, 10], np.int64), tri)
assert list(tri) == [13, -1]
folder = os.environ["NUMBA_CACHE_DIR"]
files = [f for _, _, fs in os.walk(folder) for f in fs]
print("PROBE " + json.dumps(dict(folder=folder, mode=os.stat(folder).st_mode, files=len(files),
      signatures=len(kernels.hit_triangles.signatures), tmp=tempfile.gettempdir())))
"""


def _probe(env_over, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(PYTHONPATH=REPO, TMPDIR=str(tmp_path / "tmp"), **env_over)
    os.makedirs(tmp_path / "tmp", exist_ok=True)
    r = subprocess.run([sys.executable, "-c", PROBE], cwd=str(tmp_path), env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stdout + r.stderr
    line = [l for l in r.stdout.splitlines() if l.startswith("PROBE ")][0]
    return json.loads(line[6:]), r.stderr


def test_kernels_are_cached_in_the_private_user_cache(tmp_path):
    home = tmp_path / "home"
    home.mkdir(mode=0o700)
    got, err = _probe({"HOME": str(home)}, tmp_path)
    assert got["folder"] == str(home / ".cache" / "duality" / "numba")
    assert stat.S_IMODE(got["mode"]) == 0o700 and got["files"] > 0 and got["signatures"] == 1
    assert "temporary" not in err, err
    # XDG_CACHE_HOME, when set, is the user cache
    got, _ = _probe({"HOME": str(home), "XDG_CACHE_HOME": str(tmp_path / "xdg")}, tmp_path)
    assert got["folder"] == str(tmp_path / "xdg" / "duality" / "numba") and got["files"] > 0


@pytest.mark.parametrize("case", ["missing", "open to others"])
def test_an_unusable_home_compiles_into_a_private_temporary_folder(tmp_path, case):
    """A HOME that does not exist and cannot be made (below a file), or a cache below a
    folder every user can write: the kernels still compile and are cached for the session in
    a private temporary folder, which one line names, with the reason."""
    if case == "missing":
        (tmp_path / "a_file").write_text("")
        env = {"HOME": str(tmp_path / "a_file" / "home")}
    else:
        open_dir = tmp_path / "open"
        open_dir.mkdir()
        os.chmod(open_dir, 0o777)
        env = {"HOME": str(tmp_path), "XDG_CACHE_HOME": str(open_dir / "cache")}
    got, err = _probe(env, tmp_path)
    assert got["signatures"] == 1 and got["files"] > 0
    assert os.path.dirname(got["folder"]) == got["tmp"] and stat.S_IMODE(got["mode"]) == 0o700
    assert "temporary folder" in err and got["folder"] in err, err
    assert ("is not a folder" if case == "missing" else "writable by other users") in err, err
    assert not os.path.exists(got["folder"]), "the session's folder outlived it"
    if case == "open to others":
        assert os.listdir(open_dir) == [], "made something below a folder others can write"


def test_a_given_cache_folder_is_kept(tmp_path):
    """NUMBA_CACHE_DIR set (by the user, or by the render's parent process for its workers)."""
    got, _ = _probe({"HOME": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "given")}, tmp_path)
    assert got["folder"] == str(tmp_path / "given") and got["files"] > 0


def test_an_extension_folder_comes_first(tmp_path, monkeypatch):
    from core import cachedir
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    ext = tmp_path / "ext"
    ext.mkdir(mode=0o700)
    assert cachedir.choose(str(ext)) == (str(ext / "numba"), None)
    assert cachedir.choose(None) == (str(tmp_path / "cache" / "duality" / "numba"), None)
    os.chmod(ext, 0o777)         # not ours alone: the user cache instead
    assert cachedir.choose(str(ext)) == (str(tmp_path / "cache" / "duality" / "numba"), None)


def test_without_numba_the_core_says_so(tmp_path):
    code = ("import sys; sys.modules['numba'] = None\n"      # import numba raises ImportError
            "try:\n    import core.kernels\nexcept ImportError as e:\n    print('ERR', e.name, e)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=str(tmp_path), capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=REPO, HOME=str(tmp_path)), timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("ERR numba ") and "needs numba" in r.stdout, r.stdout
