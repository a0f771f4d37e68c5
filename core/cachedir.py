"""Where the compiled kernels are kept, and the rule for every folder Duality writes code into.

numba caches each kernel's machine code (and pickled metadata it loads back) in a folder:
whoever can write into that folder can make the renderer run their code. So the folder is
per user and private (private_folder: the rule, which the add-on's unpacked wheels follow
too), and NUMBA_CACHE_DIR names it before numba is first imported (numba picks a cache
folder per kernel when the kernel is defined):

  * inside Blender >= 4.2, the extension's own user folder (the add-on passes it);
  * else $XDG_CACHE_HOME/duality/numba, or ~/.cache/duality/numba (the CLI, plain Python,
    Blender 3.4's legacy add-on);
  * when neither can be used (no HOME, a read-only one, a folder others can write): a
    private temporary folder of this process, removed at exit. The kernels then compile
    once per session (the render's worker processes share the folder through the
    environment) and one line says why.

A NUMBA_CACHE_DIR already set is kept: the user's choice, or the one a parent process made
for its render workers.

Standard library only: the add-on's dependency loader (addon/deps.py) uses it before numpy
or numba can be imported."""
from __future__ import annotations

import atexit
import os
import shutil
import stat
import sys
import tempfile

SUBFOLDER = os.path.join("duality", "numba")       # below the user cache
_SESSION: list = []                                 # the temporary folder, once made


def user_cache() -> str:
    """The user's cache folder: $XDG_CACHE_HOME, else ~/.cache."""
    return os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")


def unsafe(path: str, own: bool) -> str | None:
    """Why another user could change what is in the folder `path`, or None. Our own folders
    (`own`) must belong to this user and be writable by no one else; a folder above them must
    belong to this user or root and be writable by others only with the sticky bit (as /tmp),
    so that no one else can rename or replace what is below it."""
    if not hasattr(os, "getuid"):       # no POSIX owners (the zip bundles Linux wheels only)
        return None
    st = os.stat(path)
    if not stat.S_ISDIR(st.st_mode):
        return f"{path} is not a folder"
    uid = os.getuid()
    open_to_others = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    if own:
        if st.st_uid != uid:
            return f"{path} belongs to another user (uid {st.st_uid})"
        if open_to_others:
            return f"{path} is writable by other users (mode {stat.S_IMODE(st.st_mode):o})"
        return None
    if st.st_uid not in (uid, 0):
        return f"{path} belongs to another user (uid {st.st_uid})"
    if open_to_others and not st.st_mode & stat.S_ISVTX:
        return f"{path} is writable by other users (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def check_chain(path: str, root: str) -> None:
    """OSError unless `path` and every folder above it pass unsafe (those from `root` down
    as our own), through symbolic links; a `path` below `root` must stay below it."""
    def below(p, top):
        return p == top or p.startswith(top + os.sep)
    real_root, real = os.path.realpath(root), os.path.realpath(path)
    if below(os.path.abspath(path), os.path.abspath(root)) and not below(real, real_root):
        raise OSError(f"not used: {path} leads out of {root} (a symbolic link)")
    while True:
        why = unsafe(real, own=below(real, real_root))
        if why:
            raise OSError(f"not used: {why}")
        parent = os.path.dirname(real)
        if parent == real:
            return
        real = parent


def private_folder(root: str, sub: str) -> str:
    """root/sub, made if missing (mode 0700), when only this user can change what is in it
    (checked before anything is made in it, and after); else OSError saying why."""
    folder = os.path.abspath(os.path.join(root, sub))
    missing = []
    while not os.path.exists(folder):
        missing.append(folder)
        folder = os.path.dirname(folder)
    check_chain(folder, root)
    for path in reversed(missing):      # os.makedirs gives the folders above the last one umask's mode
        os.mkdir(path, 0o700)
    folder = os.path.join(root, sub)
    check_chain(folder, root)
    return folder


def _writable(folder: str) -> None:
    """OSError unless a file can be made in `folder` (as numba tries before it uses one)."""
    tempfile.TemporaryFile(dir=folder).close()


def _session_folder() -> str:
    """A folder of this process only (mkdtemp: mode 0700), removed at exit."""
    if not _SESSION:
        folder = tempfile.mkdtemp(prefix="duality-numba-")
        atexit.register(shutil.rmtree, folder, True)
        _SESSION.append(folder)
    return _SESSION[0]


def choose(user_folder: str | None = None) -> tuple:
    """(the kernel cache folder, None or why the per-user folders were not used): `user_folder`
    /numba (an extension's own folder), else the user cache's duality/numba, each only when
    private and writable; else a private temporary folder."""
    candidates = [(user_folder, "numba")] if user_folder else []
    candidates.append((user_cache(), SUBFOLDER))
    errors = []
    for root, sub in candidates:
        try:
            folder = private_folder(root, sub)
            _writable(folder)
            return folder, None
        except OSError as e:
            errors.append(f"{os.path.join(root, sub)}: {e}")
    return _session_folder(), "; ".join(errors)


def configure(user_folder: str | None = None) -> str:
    """Set NUMBA_CACHE_DIR (unless it is set already) before numba is imported; returns it."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return given
    folder, why = choose(user_folder)
    if why:
        print(f"Duality: compiled kernels are kept in the temporary folder {folder} for this session "
              f"only (they compile again in the next one), since no per-user cache folder can be "
              f"used: {why}", file=sys.stderr)
    os.environ["NUMBA_CACHE_DIR"] = folder
    return folder
