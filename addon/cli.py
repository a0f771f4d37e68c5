"""The `duality` command: `duality render SCENE.blend ...` and `duality package ...`.

`render` goes through the bpy module with the add-on's own engine (the same code as F12 and
`blender -b`): open the file, register the add-on, select the DUALITY engine, override only the
settings given on the command line (the rest keep the values saved in the file's scene.duality),
and let Blender write the image: a multilayer EXR with every pass, or a PNG of Combined.

Nothing the user had is lost: every file is written under a temporary name beside its final
one and moved onto it (os.replace) only once the render finished, was not cancelled and every
file was written; an output that is the scene itself, or another output, is refused before
rendering. Ctrl-C cancels the render (exit status 130), leaving the previous files as they were.

User errors (a missing file, a bad option, a scene without camera, an engine error) end with one
line on stderr and exit status 1 (2 for usage errors, as argparse does); never a traceback.
Set DUALITY_DEBUG=1 to get the traceback of an unexpected error.
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import os
import signal
import sys
import tempfile
import threading
import time

PROG = "duality"

# CLI option -> (scene.duality property, conversion). Only options given are applied.
OVERRIDES = (
    ("integrator", "integrator", str.upper),
    ("samples", "samples", int),
    ("max_length", "max_length", int),
    ("rr_start", "rr_start", int),
    ("mis", "mis", str.upper),
    ("seed", "seed", int),
    ("pattern", "sampling_pattern", str.upper),
    ("time_limit", "time_limit", float),
    ("threads", "threads", int),
    ("workers", "parallel", str.upper),
    ("technique_passes", "technique_passes", bool),
    ("technique_max_length", "technique_max_length", int),
    ("denoise", "denoise", bool),
    ("unweighted", "technique_unweighted", bool),
    ("dask", "dask_scheduler", str),
)
SETTINGS = [prop for _, prop, _ in OVERRIDES]

INT_MAX = 2**31 - 1                  # Blender's IntProperty limit

# The first bytes of a .blend: plain, gzip-compressed (Blender < 3.0) or zstd-compressed (>= 3.0).
BLEND_MAGIC = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")


class CLIError(Exception):
    """A problem the user can fix; its message is all they see."""


# --------------------------------------------------------------------------- arguments

def _positive(name, lo=1, kind=int):
    def conv(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}")
        if kind is int and not lo <= v <= INT_MAX:
            raise argparse.ArgumentTypeError(f"{name} must be between {lo} and {INT_MAX}, got {text!r}")
        if kind is float and not (math.isfinite(v) and v >= lo):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number >= {lo}, got {text!r}")
        return v
    return conv


def _resolution(text):
    parts = text.lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution must be WIDTHxHEIGHT, like 640x480, got {text!r}")
    if not (1 <= w <= 65536 and 1 <= h <= 65536):
        raise argparse.ArgumentTypeError(f"resolution must be between 1x1 and 65536x65536, got {text!r}")
    return w, h


def _dask_address(text):
    from ._core import core_module
    try:
        return core_module("cluster").parse_address(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e))


def _frames(text):
    first, sep, last = text.partition("..")
    try:
        a, b = int(first), int(last if sep else first)
    except ValueError:
        raise argparse.ArgumentTypeError(f"frames must be A..B (or one frame A), like 1..250, got {text!r}")
    if not (-1048574 <= a <= b <= 1048574):             # Blender's frame range
        raise argparse.ArgumentTypeError(f"frames must be A..B with A <= B, within Blender's frames "
                                         f"(-1048574..1048574), got {text!r}")
    return range(a, b + 1)


def frame_path(path: str, frame: int) -> str:
    """A frame's file: the last run of '#' in the name becomes the frame number, zero-padded
    to its length (as Blender's output path), else the number comes before the extension
    with four digits (out.exr -> out0001.exr)."""
    folder, name = os.path.split(path)
    stem, ext = os.path.splitext(name)
    end = stem.rfind("#")
    if end < 0:
        return os.path.join(folder, f"{stem}{frame:04d}{ext}")
    start = end
    while start > 0 and stem[start - 1] == "#":
        start -= 1
    digits = f"{abs(frame):0{end - start + 1}d}"
    return os.path.join(folder, stem[:start] + ("-" if frame < 0 else "") + digits + stem[end + 1:] + ext)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Duality: a bidirectional path tracer for Blender. Render .blend files "
                    "through the bpy module, or package the add-on for Blender.")
    p.add_argument("--version", action="store_true", help="print the version and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser(
        "render", help="render a .blend file with the Duality engine",
        description="Render SCENE.blend with the Duality engine through the bpy module. "
                    "Options not given keep the values saved in the file (Render properties > Duality).")
    r.add_argument("scene", metavar="SCENE.blend", help="the .blend file to render")
    r.add_argument("--scene-name", metavar="NAME", help="the scene to render (default: the file's active scene)")
    r.add_argument("--integrator", type=str.lower, choices=("pt", "lt", "bpt"),
                   help="path tracing, light tracing or bidirectional path tracing")
    r.add_argument("--samples", type=_positive("samples"), metavar="N", help="samples per pixel")
    r.add_argument("--max-length", type=_positive("max-length"), metavar="K", help="longest path, in edges")
    r.add_argument("--rr-start", type=_positive("rr-start", 0), metavar="K",
                   help="Russian roulette from this many edges on")
    r.add_argument("--mis", type=str.lower, choices=("balance", "power", "uniform"),
                   help="multiple importance sampling heuristic (bpt)")
    r.add_argument("--seed", type=_positive("seed", 0), metavar="S", help="random seed")
    r.add_argument("--pattern", type=str.lower, choices=("sobol", "random"),
                   help="a pixel's samples stratified (Owen-scrambled Sobol) or independent")
    r.add_argument("--time-limit", type=_positive("time-limit", 0, float), metavar="SECONDS",
                   help="stop after this many seconds (0: no limit)")
    r.add_argument("--threads", type=_positive("threads", 0), metavar="N",
                   help="render threads (0: all cores; more than the machine's cores: as many as it has)")
    r.add_argument("--workers", choices=("processes", "threads"),
                   help="render in worker processes (default: faster) or in threads of one process")
    r.add_argument("--technique-passes", action=argparse.BooleanOptionalAction, default=None,
                   help="add one pass per technique s{s}_t{t} (--no-technique-passes: none)")
    r.add_argument("--technique-max-length", type=_positive("technique-max-length"), metavar="K",
                   help="technique passes for path lengths up to K")
    # the options' earlier names, still accepted so that farm scripts keep working
    r.add_argument("--strategy-passes", dest="technique_passes", action=argparse.BooleanOptionalAction,
                   default=None, help=argparse.SUPPRESS)
    r.add_argument("--strategy-max-length", dest="technique_max_length", type=_positive("strategy-max-length"),
                   help=argparse.SUPPRESS)
    r.add_argument("--unweighted", action=argparse.BooleanOptionalAction, default=None,
                   help="also add the unweighted technique passes s{s}_t{t}_unweighted")
    r.add_argument("--denoise", action=argparse.BooleanOptionalAction, default=None,
                   help="denoise Combined with Open Image Denoise (the raw image goes to the Noisy Image pass)")
    r.add_argument("--frames", type=_frames, metavar="A..B",
                   help="render frames A to B of the animation, one file per frame per --output "
                        "('#' in its name marks where the frame number goes; else it comes before the "
                        "extension: out.exr -> out0001.exr); default: the file's current frame, to --output as given")
    r.add_argument("--dask", type=_dask_address, metavar="ADDRESS",
                   help="render on a Dask cluster: tcp://HOST:PORT of a running scheduler, or local:N for N "
                        "worker processes on this machine (each worker needs the project installed: "
                        "pip install '.[dask]' in a checkout of the project)")
    r.add_argument("--resolution", type=_resolution, metavar="WxH",
                   help="image size in pixels (sets the resolution percentage to 100, or to 25 "
                        "for a side under 4 pixels, the least Blender stores)")
    r.add_argument("--output", "-o", metavar="OUT.exr|OUT.png", action="append",
                   help="multilayer EXR with every pass, or PNG of Combined; '//' means beside "
                        "the .blend (default: SCENE.exr in the current folder); give it twice "
                        "for both files from one render")
    r.add_argument("--stats", metavar="OUT.json",
                   help="write render time, samples, rays, rays/s and time inside Embree as JSON")
    r.set_defaults(func=cmd_render)

    k = sub.add_parser(
        "package", help="write the installable add-on zip",
        description="Write a zip that Blender >= 4.2 installs as an extension (Install from Disk) "
                    "and Blender 3.4 as a legacy add-on (Preferences > Add-ons > Install), with the "
                    "renderer and the Linux x86-64 wheels of embreex, numba, llvmlite, OpenImageIO "
                    "and numpy bundled.")
    k.add_argument("--output", "-o", metavar="DIR", default="dist", help="folder for the zip (default: dist)")
    k.add_argument("--blender-python", default="3.11", choices=("3.11", "3.13"),
                   help="the Python version of the target Blender: 3.11 for Blender 4.2-5.0 and "
                        "Debian 12's Blender 3.4, 3.13 for Debian 13's (default: 3.11)")
    k.add_argument("--wheel-cache", metavar="DIR",
                   help="where downloaded wheels are kept (default: ~/.cache/duality/wheels)")
    k.add_argument("--offline", action="store_true", help="use only wheels already in the cache")
    k.set_defaults(func=cmd_package)
    return p


# --------------------------------------------------------------------------- render

def _check_blend(path: str) -> str:
    path = os.path.abspath(os.path.expanduser(path))
    if not os.path.exists(path):
        raise CLIError(f"no such file: {path}")
    if not os.path.isfile(path):
        raise CLIError(f"not a file: {path}")
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as e:
        raise CLIError(f"cannot read {path}: {e.strerror}")
    if not head.startswith(BLEND_MAGIC):
        raise CLIError(f"not a .blend file: {path}")
    return path


def _output_path(path: str | None, blend: str) -> str:
    if path is None:
        path = os.path.splitext(os.path.basename(blend))[0] + ".exr"
    if path.startswith("//"):            # Blender's "relative to the .blend" prefix
        path = os.path.join(os.path.dirname(blend), path[2:])
    return os.path.abspath(os.path.expanduser(path))


def _check_writable(path: str, option: str) -> None:
    """`path` can be replaced by a new file: it is no folder, and its folder takes a new file
    for real (os.access says yes to root on /proc or a read-only mount)."""
    real = os.path.realpath(path)
    if os.path.isdir(real):
        raise CLIError(f"{option} {path} is a folder")
    folder = os.path.dirname(real)
    try:
        fd, probe = tempfile.mkstemp(prefix=".duality-", suffix=".probe", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise CLIError(f"{option}: cannot write into {folder}: {e.strerror or e}")


def _check_output(path: str | None, blend: str) -> tuple:
    path = _output_path(path, blend)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".exr", ".png"):
        raise CLIError(f"--output must end in .exr (multilayer EXR) or .png, got {path}")
    folder = os.path.dirname(os.path.realpath(path))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise CLIError(f"cannot create the output folder {folder}: {e.strerror}")
    _check_writable(path, "--output")
    return path, ext


def _check_stats(path: str | None) -> str | None:
    if path is None:
        return None
    path = os.path.abspath(os.path.expanduser(path))
    if not path.lower().endswith(".json"):
        raise CLIError(f"--stats must end in .json, got {path}")
    if not os.path.isdir(os.path.dirname(os.path.realpath(path))):
        raise CLIError(f"--stats: no such folder: {os.path.dirname(path)}")
    _check_writable(path, "--stats")
    return path


def _same_file(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):      # symlinks resolved, the file may not exist
        return True
    try:
        return os.path.samefile(a, b)                    # hard links, case-insensitive file systems
    except OSError:
        return False


def _check_distinct(files) -> None:
    """No file written is the scene or another file written: `files` is [(what, path)], the
    scene first."""
    for i, (what_a, a) in enumerate(files):
        for what_b, b in files[i + 1:]:
            if not _same_file(a, b):
                continue
            if i == 0:
                raise CLIError(f"{what_b} {b} is the scene file {a}: rendering would overwrite it")
            raise CLIError(f"{what_a} {a} and {what_b} {b} are the same file")


def _temp_path(path: str, n: int) -> str:
    """Where `path` is written before it replaces the file: beside the real file (os.replace
    stays on one file system), hidden, named after this process, ending in the extension that
    tells Blender the format, and without '#', which Blender turns into the frame number;
    `n` tells apart the files of one render."""
    return _temp_name(path, n, os.getpid())


def _temp_name(path: str, n: int, pid) -> str:
    folder, name = os.path.split(os.path.realpath(path))
    stem, ext = os.path.splitext(name)
    stem = stem.replace('#', '_').encode()[:200].decode(errors="ignore")   # a name is 255 bytes
    return os.path.join(folder, f".{stem}.tmp-{pid}-{n}{ext}")


def _remove_stale_temps(path: str, n: int) -> None:
    """Temporary files of `path` left by renders that were killed (their process is gone)."""
    pattern = _temp_name(path, n, "*")
    prefix, suffix = pattern.split("*")
    for tmp in glob.glob(glob.escape(prefix) + "*" + glob.escape(suffix)):
        pid = tmp[len(prefix):len(tmp) - len(suffix)]
        if pid.isdigit() and not _alive(int(pid)):
            _remove_quietly(tmp)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return False                     # this process has not written it yet: an old one's
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:              # another user's live process
        return True
    return True


def _remove_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:                      # never written, or already moved onto its final name
        pass


def _write_json(tmp: str, doc: dict, path: str) -> None:
    try:
        with open(tmp, "w") as f:
            json.dump(_json_safe(doc), f, indent=2)
            f.write("\n")
    except OSError as e:
        raise CLIError(f"cannot write {path}: {e.strerror}")


def _move_into_place(moves) -> None:
    """The last step: each finished temporary file replaces its final name (through a symlink,
    onto the file it points to). Each move is atomic, the set is not: if a later one fails,
    the earlier outputs are already the new ones (the command then fails, naming the file)."""
    for tmp, final in moves:
        try:
            os.replace(tmp, os.path.realpath(final))
        except OSError as e:
            raise CLIError(f"cannot write {final}: {e.strerror}")


# --------------------------------------------------------------------------- Ctrl-C

_INTERRUPTED = threading.Event()
_TEMPS: list = []                        # the temporary files of the render under way


def _on_sigint(signum, frame):
    # Flags only: a KeyboardInterrupt raised inside the engine escapes into Blender, which
    # prints it and writes the half-rendered image as if the render had finished. A second
    # Ctrl-C, while the first waits for a step that cannot stop (a huge mesh going into
    # Embree), ends the process at once.
    if _INTERRUPTED.is_set():
        for tmp in list(_TEMPS):
            _remove_quietly(tmp)
        print(f"{PROG} render: interrupted", file=sys.stderr, flush=True)
        os._exit(130)
    _INTERRUPTED.set()
    flag = getattr(sys.modules.get("addon.engine"), "CANCEL", None)
    if flag is not None:
        flag.set()


def _catch_sigint():
    """Install the Ctrl-C handler (again once bpy is imported and the file loaded, in case
    they set their own); returns the handler it replaced (None off the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGINT, _on_sigint)


def _check_interrupt() -> None:
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


def _reset_interrupt() -> None:
    _INTERRUPTED.clear()
    flag = getattr(sys.modules.get("addon.engine"), "CANCEL", None)
    if flag is not None:
        flag.clear()


def _import_bpy():
    try:
        import bpy
    except ImportError as e:
        raise CLIError(f"the bpy module is not available in {sys.executable} ({e}); "
                       "install the project with its 'blender' extra (bpy==5.0.1)")
    return bpy


def _unregister_quietly(addon):
    try:
        addon.unregister()
    except Exception:            # already unregistered, or Blender is shutting down: nothing to undo
        pass


def _register_addon(bpy):
    """Register the add-on of this repository (the engine, scene.duality, the panels)."""
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if repo not in sys.path:             # `core` and `addon` import from the repository root
        sys.path.insert(0, repo)
    try:
        import addon
    except Exception as e:
        raise CLIError(f"the Duality add-on does not import: {type(e).__name__}: {e}")
    if getattr(addon, "_duality_cli_registered", False):
        return addon
    if not hasattr(addon, "register"):
        raise CLIError("addon/__init__.py has no register(): the add-on is not ready")
    try:
        addon.register()
    except Exception as e:
        raise CLIError(f"registering the Duality add-on failed: {type(e).__name__}: {e}")
    addon._duality_cli_registered = True
    # The bpy module of Blender 4.2 crashes at interpreter exit (SIGSEGV) while a Python
    # RenderEngine is still registered; unregister first.
    import atexit
    atexit.register(_unregister_quietly, addon)
    # Say what is missing before opening the file, not after an empty render.
    eng = sys.modules.get("addon.engine")
    check = getattr(eng, "dependency_problem", None)
    msg = check() if callable(check) else getattr(sys.modules.get("addon.deps"), "MESSAGE", None)
    if msg:
        raise CLIError(msg)
    return addon


def _blender_error(e: Exception) -> str:
    """bpy.ops raise RuntimeError('Error: ...\\n') for operator and engine error reports."""
    text = str(e).strip()
    lines = [l.strip() for l in text.splitlines() if l.strip()]
    lines = [l[len("Error: "):] if l.startswith("Error: ") else l for l in lines]
    return "; ".join(lines) or type(e).__name__


def _open(bpy, path: str):
    try:
        bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    except RuntimeError as e:
        raise CLIError(f"Blender cannot open {path}: {_blender_error(e)}")


def _scene(bpy, name: str | None):
    if name is None:
        scene = bpy.context.scene
        if scene is None:
            raise CLIError("the file has no scene")
        return scene
    scene = bpy.data.scenes.get(name)
    if scene is None:
        names = ", ".join(repr(s.name) for s in bpy.data.scenes)
        raise CLIError(f"no scene named {name!r} (the file has {names})")
    return scene


def _apply_settings(scene, args) -> dict:
    """Set the options given, check Blender kept them (properties clamp silently), and return
    every setting as the render will use it."""
    try:
        scene.render.engine = "DUALITY"
    except TypeError:
        raise CLIError("the DUALITY render engine is not registered (the add-on did not register it)")
    props = getattr(scene, "duality", None)
    if props is None:
        raise CLIError("the add-on registered no scene.duality settings")
    for opt, prop, conv in OVERRIDES:
        value = getattr(args, opt)
        if value is None:
            continue
        if not hasattr(props, prop):
            raise CLIError(f"--{opt.replace('_', '-')}: the add-on has no setting scene.duality.{prop}")
        value = conv(value)
        try:
            setattr(props, prop, value)
        except (TypeError, ValueError) as e:
            raise CLIError(f"--{opt.replace('_', '-')} {value}: {e}")
        got = getattr(props, prop)
        if (abs(got - value) > 1e-6 if isinstance(value, float) else got != value):
            raise CLIError(f"--{opt.replace('_', '-')} {getattr(args, opt)} is out of the range the add-on "
                           f"allows for scene.duality.{prop} (it became {got})")
    if args.workers == "processes":
        # the core reads scene.duality's PROCESSES as 'auto' (processes only when the render
        # outweighs their start-up); asked for by name, they are forced
        os.environ["DUALITY_PARALLEL"] = "processes"
    if args.resolution:
        _set_resolution(scene.render, *args.resolution)
    used = {p: getattr(props, p) for p in SETTINGS if hasattr(props, p)}
    for k, v in used.items():
        if isinstance(v, str):
            used[k] = v.lower()
    pct = scene.render.resolution_percentage / 100.0
    used["resolution"] = [int(scene.render.resolution_x * pct), int(scene.render.resolution_y * pct)]
    return used


def _set_resolution(render, w: int, h: int) -> None:
    """Blender stores resolution_x/y >= 4 and clamps smaller values silently: a side under
    4 pixels is rendered as 4x the size at 25 %, which Blender scales down exactly."""
    scale = 1 if min(w, h) >= 4 else 4
    if max(w, h) * scale > 65536:
        raise CLIError(f"--resolution {w}x{h}: Blender stores at least 4 pixels a side, so an image "
                       f"with a side under 4 pixels can be at most {65536 // 4} pixels on its other side")
    render.resolution_x, render.resolution_y = w * scale, h * scale
    render.resolution_percentage = 100 // scale
    pct = render.resolution_percentage
    got = (render.resolution_x * pct // 100, render.resolution_y * pct // 100)
    if got != (w, h):
        raise CLIError(f"--resolution {w}x{h}: Blender kept {got[0]}x{got[1]}")


def _cap_threads(args) -> None:
    cores = os.cpu_count() or 1
    if args.threads is not None and args.threads > cores:
        print(f"{PROG} render: warning: --threads {args.threads} is more than the {cores} cores of "
              f"this machine; rendering with {cores}", file=sys.stderr)
        args.threads = cores


def _set_output(scene, path: str, ext: str) -> None:
    r = scene.render
    im = r.image_settings
    r.filepath = path
    r.use_file_extension = True          # `path` already ends in it, so Blender keeps it as is
    multilayer = ext == ".exr"
    if hasattr(im, "media_type"):        # Blender >= 5.0 picks the media type before the format
        im.media_type = "MULTI_LAYER_IMAGE" if multilayer else "IMAGE"
    im.file_format = "OPEN_EXR_MULTILAYER" if multilayer else "PNG"
    if multilayer:
        im.color_depth = "32"            # full float: the passes are measurements
        im.exr_codec = "ZIP"


def _engine_record():
    """What the engine recorded about its last render: addon.engine.LAST_RENDER (a dict with
    ok, error, cancelled, warnings and the core's stats), or None if it records nothing."""
    eng = sys.modules.get("addon.engine")
    rec = getattr(eng, "LAST_RENDER", None)
    if isinstance(rec, dict) and rec:
        return rec
    stats = getattr(eng, "LAST_STATS", None)         # an older engine's name for the stats alone
    stats = getattr(stats, "stats", stats)
    return {"stats": dict(stats)} if isinstance(stats, dict) else None


def _json_safe(v):
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    try:
        return v.item()                  # numpy scalars
    except Exception:
        return str(v)


def _render_result_image(bpy):
    """The image holding the render result: found by its type, as Blender finds it (a file
    may have renamed "Render Result")."""
    for img in bpy.data.images:
        if img.type == "RENDER_RESULT":
            return img
    raise CLIError("Blender kept no render result image")


def _render(bpy, scene, path: str, ext: str, tmp: str):
    """Render, Blender writing the first output to `tmp`; returns the engine's record and the
    seconds taken. Raises unless the render finished, uncancelled, and `tmp` was written."""
    _set_output(scene, tmp, ext)
    eng = sys.modules.get("addon.engine")
    for name in ("LAST_RENDER", "LAST_STATS"):       # never report an earlier render's stats
        if isinstance(getattr(eng, name, None), dict):
            getattr(eng, name).clear()
    _check_interrupt()
    t0 = time.perf_counter()
    result = _quiet_render(lambda: bpy.ops.render.render(write_still=True, scene=scene.name), "render failed")
    total = time.perf_counter() - t0
    _check_interrupt()                    # Ctrl-C during the render: whatever was written goes
    record = _engine_record() or {}
    for w in record.get("warnings") or ():
        print(f"{PROG} render: warning: {w}", file=sys.stderr)
    if record.get("error"):
        raise CLIError(f"render failed: {record['error']}")
    if record.get("cancelled"):
        raise CLIError("the render was cancelled")
    if "FINISHED" not in result:
        raise CLIError(f"render did not finish ({', '.join(sorted(result))})")
    if not os.path.isfile(tmp) or os.path.getsize(tmp) == 0:
        raise CLIError(f"Blender did not write {path}")
    return record, total


def _quiet_render(call, what: str):
    """call() (a Blender render) with the engine's warnings kept for this command to print
    once, on stderr; Blender's errors as a CLIError starting with `what`."""
    quiet = getattr(sys.modules.get("addon.engine"), "CALLER_PRINTS_WARNINGS", None)
    if quiet is not None:
        quiet.set()
    try:
        return call()
    except RuntimeError as e:
        _check_interrupt()
        raise CLIError(f"{what}: {_blender_error(e)}")
    finally:
        if quiet is not None:
            quiet.clear()


def _save_extra(bpy, scene, path: str, ext: str, tmp: str) -> None:
    """A further output from the same render result, written to `tmp`."""
    _set_output(scene, tmp, ext)
    try:
        _render_result_image(bpy).save_render(filepath=tmp, scene=scene)
    except RuntimeError as e:
        raise CLIError(f"cannot write {path}: {_blender_error(e)}")
    if not os.path.isfile(tmp) or os.path.getsize(tmp) == 0:
        raise CLIError(f"Blender did not write {path}")


def _stats_doc(bpy, blend, scene, outputs, used, total, stats) -> dict:
    doc = {
        "scene": blend,
        "scene_name": scene.name,
        "frame": scene.frame_current,
        "output": outputs[0],
        "outputs": list(outputs),
        "blender_version": bpy.app.version_string,
        "settings": used,
        "total_seconds": total,                  # export + render + writing the file
        "render_seconds": None, "samples": None, "spp": None, "rays": None,
        "rays_per_second": None, "embree_seconds": None,
        "engine_stats": None,
    }
    if stats:
        doc.update({
            "render_seconds": stats.get("wall_seconds"),
            "samples": stats.get("samples"),
            "spp": stats.get("spp"),
            "rays": stats.get("rays"),
            "rays_per_second": stats.get("rays_per_second"),
            "embree_seconds": stats.get("embree_seconds"),
            "engine_stats": stats,
        })
    else:
        doc["warning"] = "the engine kept no statistics (addon.engine.LAST_RENDER['stats'])"
        print(f"{PROG} render: warning: {doc['warning']}", file=sys.stderr)
    return doc


def _prestart_workers(args) -> None:
    """Start the render workers now, when --resolution and --samples make the render
    large (addon.batching.small_render, as the engine): they import the renderer and load
    its compiled kernels while bpy imports and the scene is read and exported (the file's
    own thread count is not known yet: all cores unless --threads says otherwise). Else
    the engine decides once the file is read."""
    from ._core import core_module
    if args.workers == "threads" or os.environ.get("DUALITY_PARALLEL", "").strip().lower() == "threads":
        return
    from .batching import small_render
    if not (args.resolution and args.samples) or small_render(args.resolution[0] * args.resolution[1] * args.samples):
        return
    count, _ = core_module("render").worker_count(args.threads or 0)
    core_module("workers").prestart(count, (args.integrator,) if args.integrator else ("pt", "bpt"))


def _start(args):
    """Everything before the render: check the files, import bpy, register the add-on, open
    the scene and apply the options; Ctrl-C is looked at between the steps."""
    blend = _check_blend(args.scene)
    outputs = [_check_output(o, blend) for o in (args.output or [None])]
    stats_path = _check_stats(args.stats)
    _check_distinct([("the scene", blend)]
                    + [("--output" if args.output else "the default output", p) for p, _ in outputs]
                    + ([("--stats", stats_path)] if stats_path else []))
    _cap_threads(args)
    _prestart_workers(args)
    _check_interrupt()
    bpy = _import_bpy()
    _catch_sigint()
    _check_interrupt()
    _register_addon(bpy)
    _check_interrupt()
    _open(bpy, blend)
    _catch_sigint()
    _check_interrupt()
    scene = _scene(bpy, args.scene_name)
    if scene.camera is None:
        raise CLIError(f"scene {scene.name!r} has no camera")
    used = _apply_settings(scene, args)
    return bpy, blend, scene, outputs, stats_path, used


def _render_and_write(args) -> int:
    bpy, blend, scene, outputs, stats_path, used = _start(args)
    if args.frames is None:
        _render_frame(bpy, blend, scene, outputs, stats_path, used)
        return 0
    from . import frames as ahead
    address = scene.duality.dask_scheduler.strip()
    frames = list(args.frames)
    try:
        if address:
            _issue_ahead(bpy, scene, frames[0])
        for i, f in enumerate(frames):
            if address and i + 1 < len(frames):      # the workers go on to it as this frame ends
                _issue_ahead(bpy, scene, frames[i + 1])
            scene.frame_set(f)
            outs = [(frame_path(p, f), ext) for p, ext in outputs]
            stats_f = frame_path(stats_path, f) if stats_path else None
            _check_distinct([("the scene", blend)] + [("--output", p) for p, _ in outs]
                            + ([("--stats", stats_f)] if stats_f else []))
            _render_frame(bpy, blend, scene, outs, stats_f, used)
    finally:
        ahead.drop_all()
    return 0


def _issue_ahead(bpy, scene, frame: int) -> None:
    """Export `frame` and issue its chunks to the cluster (addon.frames). A frame that
    cannot be issued is left to its own render, which says why, after the frames before it."""
    from . import frames as ahead
    try:
        _quiet_render(lambda: ahead.issue(bpy, scene, frame), f"frame {frame}")
    except CLIError:
        pass
    _check_interrupt()


def _render_frame(bpy, blend, scene, outputs, stats_path, used) -> None:
    """Render the scene's current frame and move its files into place (or none of them)."""
    finals = [p for p, _ in outputs] + ([stats_path] if stats_path else [])
    moves = [(_temp_path(p, n), p) for n, p in enumerate(finals)]
    _TEMPS[:] = [tmp for tmp, _ in moves]
    try:
        for n, (tmp, final) in enumerate(moves):
            _remove_stale_temps(final, n)
        (out, ext), tmp = outputs[0], moves[0][0]
        record, total = _render(bpy, scene, out, ext, tmp)
        for (extra, extra_ext), (extra_tmp, _) in zip(outputs[1:], moves[1:]):
            _save_extra(bpy, scene, extra, extra_ext, extra_tmp)
        stats = record.get("stats") or None
        if stats_path:
            doc = _stats_doc(bpy, blend, scene, [p for p, _ in outputs], used, total, stats)
            _write_json(moves[-1][0], doc, stats_path)
        _check_interrupt()
        _move_into_place(moves)
    finally:
        for tmp, _ in moves:
            _remove_quietly(tmp)
        _TEMPS.clear()

    for extra, _ in outputs[1:]:
        print(f"{PROG} render: wrote {extra}")
    summary = f"{used['resolution'][0]}x{used['resolution'][1]}, {used.get('integrator', '?')}"
    if stats:
        summary += f", {stats.get('spp', 0):g} spp, {stats.get('rays_per_second', 0) / 1e6:.2f} Mrays/s"
        if stats.get("parallel") == "dask":
            summary += f", Dask: {stats.get('workers', 0)} workers"
        elif stats.get("threads", 1) > 1:
            summary += f", {stats['threads']} {stats.get('parallel', 'threads')}"
    print(f"{PROG} render: wrote {out} ({summary}) in {total:.2f} s", flush=True)


def cmd_render(args) -> int:
    _reset_interrupt()
    on_main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if on_main else None
    _catch_sigint()
    forced = os.environ.get("DUALITY_PARALLEL")      # --workers processes sets it
    try:
        return _render_and_write(args)
    finally:
        if on_main:                      # None: a handler set from C; Python's own then
            signal.signal(signal.SIGINT, previous if previous is not None else signal.default_int_handler)
        _reset_interrupt()               # a later render in this process must not see it
        if forced is None:
            os.environ.pop("DUALITY_PARALLEL", None)
        else:
            os.environ["DUALITY_PARALLEL"] = forced


# --------------------------------------------------------------------------- package

def cmd_package(args) -> int:
    from . import packaging
    try:
        path = packaging.build(args.output, args.blender_python, args.wheel_cache, args.offline)
    except packaging.PackageError as e:
        raise CLIError(str(e))
    size = os.path.getsize(path) / 2**20
    print(path)
    print(f"{PROG} package: wrote {path} ({size:.1f} MiB) for Blender with Python {args.blender_python}",
          file=sys.stderr)
    return 0


# --------------------------------------------------------------------------- main

def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from . import packaging
        try:
            print(f"{PROG} {packaging.project_version()}")
        except packaging.PackageError as e:
            print(f"{PROG}: {e}", file=sys.stderr)
            return 1
        return 0
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return args.func(args)
    except CLIError as e:
        print(f"{PROG} {args.command}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if os.environ.get("DUALITY_DEBUG"):
            raise
        print(f"{PROG} {args.command}: unexpected error: {type(e).__name__}: {e} "
              "(set DUALITY_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
