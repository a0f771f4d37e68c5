"""The peers' installs: one venv each under bench/.peers/ (gitignored), from PyPI.

- LuxCore: `pyluxcore` 2.11.x (its own TBB, OIDN and Embree inside the wheel).
- Mitsuba 3: `mitsuba` (with drjit). The `scalar_rgb` variant always works; `llvm_ad_rgb`
  needs a libLLVM shared library at run time, which drjit looks for on the system: when
  it is missing and this runs as root, Debian's `libllvm19` (or the newest libllvmNN apt
  knows) is installed.
- Cycles is the bpy module of the project's own venv (no install here).

Each step reports what it did; a peer that cannot be installed is marked unavailable, with
the reason, and the benchmark goes on without it.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
PEERS_DIR = os.path.join(HERE, ".peers")
VENVS = {"luxcore": ("venv-luxcore", ["pyluxcore>=2.11,<2.12", "numpy"]),
         "mitsuba": ("venv-mitsuba", ["mitsuba", "numpy"])}
PROBES = {
    "luxcore": "import pyluxcore; print(pyluxcore.Version())",
    "mitsuba:scalar_rgb": ("import mitsuba as mi; mi.set_variant('scalar_rgb'); "
                           "mi.render(mi.load_dict(mi.cornell_box()), spp=1); print(mi.__version__)"),
    "mitsuba:llvm_ad_rgb": ("import mitsuba as mi; mi.set_variant('llvm_ad_rgb'); "
                            "mi.render(mi.load_dict(mi.cornell_box()), spp=1); print(mi.__version__)"),
}
LLVM_PACKAGES = ["libllvm19", "libllvm18", "libllvm17", "libllvm16", "libllvm15"]


def venv_python(peer: str) -> str:
    return os.path.join(PEERS_DIR, VENVS[peer][0], "bin", "python")


def _base_python() -> str:
    """A Python to make venvs with: the interpreter behind this one (a venv's base)."""
    return getattr(sys, "_base_executable", None) or shutil.which("python3") or sys.executable


def _run(cmd, timeout=1800, env=None):
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except (OSError, subprocess.TimeoutExpired) as e:
        return False, str(e)
    out = (r.stdout + r.stderr).strip().splitlines()
    return r.returncode == 0, (out[-1] if out else "")


def ensure_venv(peer: str, log) -> tuple:
    """(ok, message): the peer's venv exists with its packages (made and installed if not)."""
    folder, packages = VENVS[peer]
    py = venv_python(peer)
    if not os.path.exists(py):
        log(f"setup: creating {os.path.relpath(os.path.join(PEERS_DIR, folder))}")
        ok, msg = _run([_base_python(), "-m", "venv", os.path.join(PEERS_DIR, folder)])
        if not ok:
            return False, f"venv failed: {msg}"
    ok, msg = probe(peer if peer == "luxcore" else "mitsuba:scalar_rgb")
    if ok:
        return True, msg
    log(f"setup: pip install {' '.join(packages)} into {folder}")
    ok, msg = _run([py, "-m", "pip", "install", "-q", *packages])
    if not ok:
        return False, f"pip install failed: {msg}"
    return probe(peer if peer == "luxcore" else "mitsuba:scalar_rgb")


def probe(name: str) -> tuple:
    peer = name.split(":")[0]
    py = venv_python(peer)
    if not os.path.exists(py):
        return False, "not installed"
    return _run([py, "-c", PROBES[name]], timeout=600)


def _install_llvm(log) -> str:
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        return "no libLLVM, and not root with apt-get to install one"
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    _run(["apt-get", "update", "-qq"], timeout=600, env=env)
    for pkg in LLVM_PACKAGES:
        ok, _ = _run(["apt-cache", "show", pkg], timeout=120)
        if not ok:
            continue
        log(f"setup: apt-get install {pkg} (for Mitsuba's llvm_ad_rgb)")
        ok, msg = _run(["apt-get", "install", "-y", "-q", pkg], timeout=1200, env=env)
        return f"installed {pkg}" if ok else f"apt-get install {pkg} failed: {msg}"
    return "no libllvm package found by apt"


def setup(log=print, want_llvm=True) -> dict:
    """Install what is missing; returns {peer or variant: {"ok": bool, "detail": str}},
    also written to bench/.peers/status.json."""
    os.makedirs(PEERS_DIR, exist_ok=True)
    status = {}
    for peer in VENVS:
        ok, msg = ensure_venv(peer, log)
        status[peer if peer == "luxcore" else "mitsuba:scalar_rgb"] = {"ok": ok, "detail": msg}
    if status["mitsuba:scalar_rgb"]["ok"] and want_llvm:
        ok, msg = probe("mitsuba:llvm_ad_rgb")
        if not ok:
            how = _install_llvm(log)
            ok, msg = probe("mitsuba:llvm_ad_rgb")
            msg = f"{how}; {msg}"
        status["mitsuba:llvm_ad_rgb"] = {"ok": ok, "detail": msg}
    try:
        import bpy  # noqa: F401
        status["cycles"] = {"ok": True, "detail": f"bpy {bpy.app.version_string}"}
    except ImportError as e:
        status["cycles"] = {"ok": False, "detail": f"no bpy module: {e}"}
    with open(os.path.join(PEERS_DIR, "status.json"), "w") as f:
        json.dump(status, f, indent=1)
    for name, s in status.items():
        log(f"setup: {name}: {'ok' if s['ok'] else 'UNAVAILABLE'} ({s['detail']})")
    return status
