"""`duality render` loses nothing and never reports success on broken output: no file written
is the scene or another file written; unwritable outputs are refused before Blender opens the
scene; files are replaced only once all of them are written; Ctrl-C cancels (exit status 130,
the previous files untouched); and the options mean what they say."""
from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time

import pytest

import OpenImageIO as oiio

if importlib.util.find_spec("bpy") is None:
    pytest.skip("the bpy module is not installed", allow_module_level=True)

from test_cli import assert_clean_failure  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable
CORNELL = os.path.join(REPO, "blend_scenes", "cornell_box.blend")
QUICK = ("--samples", "1", "--resolution", "8x8", "--threads", "1")

# The CLI's own entry point, with Blender handlers a test needs (persistent: opening the scene
# keeps them). argv[1]: what to do; the rest: the command line.
DRIVER = """
import os, signal, sys
import bpy
from bpy.app.handlers import persistent

what = sys.argv[1]

@persistent
def rendering(*_):
    sys.stderr.write("RENDERING\\n")
    sys.stderr.flush()

@persistent
def killed_after_writing(*_):
    os.kill(os.getpid(), signal.SIGKILL)

if what == "announce":
    bpy.app.handlers.render_pre.append(rendering)
elif what == "kill-after-write":
    bpy.app.handlers.render_write.append(killed_after_writing)
elif what == "interrupt-then-render":
    # Ctrl-C in one render of a script that calls the CLI; what the script does next must
    # neither be cancelled nor lose Ctrl-C. The script starts with Python's own handler (a
    # process started in the background of a shell without job control inherits SIGINT
    # ignored, which the CLI rightly puts back)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    fired = []
    @persistent
    def interrupt_once(*_):
        if not fired:
            fired.append(1)
            os.kill(os.getpid(), signal.SIGINT)
    bpy.app.handlers.render_pre.append(interrupt_once)
    from addon.cli import main
    first = main(sys.argv[2:])
    import addon.engine
    bpy.ops.render.render()
    later = addon.engine.LAST_RENDER.get("cancelled")
    handler = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    sys.stderr.write(f"RESULT {first} {later} {handler}\\n")
    sys.exit(0)
elif what == "disk-full-on-json":
    import json
    def dump(*a, **k):
        raise OSError(28, "No space left on device")
    json.dump = dump
from addon.cli import main
sys.exit(main(sys.argv[2:]))
"""


def env():
    return dict(os.environ, PYTHONPATH=REPO)


def run(*args, cwd=REPO, timeout=300):
    return subprocess.run([PY, "-m", "addon.cli", *args], cwd=cwd, env=env(), capture_output=True,
                          text=True, timeout=timeout)


def run_driver(what, *args, timeout=300):
    return subprocess.run([PY, "-c", DRIVER, what, *args], cwd=REPO, env=env(), capture_output=True,
                          text=True, timeout=timeout)


def image_size(path):
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        return inp.spec().width, inp.spec().height
    finally:
        inp.close()


@pytest.fixture
def cornell(tmp_path):
    path = tmp_path / "cornell.blend"
    path.write_bytes(open(CORNELL, "rb").read())
    return path


@pytest.fixture
def corrupt(tmp_path):
    """A file that passes the CLI's .blend check but that Blender cannot open: whatever the CLI
    refuses with it, it refused before Blender read the scene."""
    path = tmp_path / "corrupt.blend"
    path.write_bytes(b"BLENDER-v300" + bytes(range(64)))
    return path


def previous(path, text="the previous image\n"):
    path.write_text(text)
    return path.read_bytes()


def leftovers(folder):
    return sorted(n for n in os.listdir(folder) if ".tmp-" in n)


# --------------------------------------------------------------------------- --stats

@pytest.mark.parametrize("target", ["scene", "image"])
def test_stats_must_be_json_and_never_replaces_the_scene_or_image(cornell, tmp_path, target):
    out = tmp_path / "out.exr"
    old_out = previous(out)
    old_scene = cornell.read_bytes()
    stats = cornell if target == "scene" else out
    r = run("render", str(cornell), "-o", str(out), "--stats", str(stats), *QUICK)
    assert_clean_failure(r, 1, "--stats must end in .json", str(stats))
    assert cornell.read_bytes() == old_scene and out.read_bytes() == old_out


# --------------------------------------------------------------------------- the input

def test_output_named_like_the_scene_is_refused(tmp_path):
    scene = tmp_path / "x.exr"            # a .blend under an image's name
    scene.write_bytes(open(CORNELL, "rb").read())
    old = scene.read_bytes()
    r = run("render", str(scene), "-o", str(scene), *QUICK)
    assert_clean_failure(r, 1, "would overwrite", str(scene))
    r = run("render", str(scene), *QUICK, cwd=str(tmp_path))      # default: x.exr in the current folder
    assert_clean_failure(r, 1, "the default output", "would overwrite")
    assert scene.read_bytes() == old


def test_output_linked_to_the_scene_is_refused(cornell, tmp_path):
    old = cornell.read_bytes()
    link = tmp_path / "link.exr"
    link.symlink_to(cornell)
    r = run("render", str(cornell), "-o", str(link), *QUICK)
    assert_clean_failure(r, 1, str(link), str(cornell), "would overwrite")
    hard = tmp_path / "hard.exr"
    os.link(cornell, hard)
    r = run("render", str(cornell), "-o", str(hard), *QUICK)
    assert_clean_failure(r, 1, str(hard), str(cornell), "would overwrite")
    assert cornell.read_bytes() == old and link.is_symlink()


def test_outputs_that_are_one_file_are_refused(corrupt, tmp_path):
    a = tmp_path / "a.exr"
    (tmp_path / "sub").mkdir()
    r = run("render", str(corrupt), "-o", str(a), "-o", str(tmp_path / "sub" / ".." / "a.exr"))
    assert_clean_failure(r, 1, "are the same file")
    assert not a.exists()


# --------------------------------------------------------------------------- writable folders

def test_unwritable_outputs_are_refused_before_rendering(corrupt, tmp_path):
    if os.path.isdir("/proc"):
        r = run("render", str(corrupt), "-o", "/proc/x.exr")
        assert_clean_failure(r, 1, "cannot write into /proc")
    folder = tmp_path / "folder.exr"
    folder.mkdir()
    r = run("render", str(corrupt), "-o", str(folder))
    assert_clean_failure(r, 1, f"--output {folder} is a folder")
    r = run("render", str(corrupt), "-o", str(tmp_path / "ok.exr"), "--stats", str(tmp_path / "folder.exr"))
    assert_clean_failure(r, 1, "--stats must end in .json")
    (tmp_path / "s.json").mkdir()
    r = run("render", str(corrupt), "-o", str(tmp_path / "ok.exr"), "--stats", str(tmp_path / "s.json"))
    assert_clean_failure(r, 1, "is a folder")
    assert leftovers(tmp_path) == [] and not (tmp_path / "ok.exr").exists()


# --------------------------------------------------------------------------- atomic writes

def test_killed_after_blender_wrote_keeps_the_previous_image(cornell, tmp_path):
    out = tmp_path / "out.exr"
    old = previous(out)
    r = run_driver("kill-after-write", "render", str(cornell), "-o", str(out), *QUICK)
    assert r.returncode == -signal.SIGKILL, r.stdout + r.stderr
    assert out.read_bytes() == old
    assert len(leftovers(tmp_path)) == 1          # the killed process's temporary image ...
    r = run("render", str(cornell), "-o", str(out), *QUICK)
    assert r.returncode == 0, r.stdout + r.stderr
    assert leftovers(tmp_path) == []              # ... goes with the next render of that output


def test_a_failure_after_the_image_keeps_every_previous_file(cornell, tmp_path):
    out, png, stats = tmp_path / "out.exr", tmp_path / "out.png", tmp_path / "s.json"
    old_out, old_stats = previous(out), previous(stats, '{"old": true}\n')
    r = run_driver("disk-full-on-json", "render", str(cornell), "-o", str(out), "-o", str(png),
                   "--stats", str(stats), *QUICK)
    assert_clean_failure(r, 1, "cannot write", str(stats), "No space left")
    assert "wrote" not in r.stdout, r.stdout
    assert out.read_bytes() == old_out and stats.read_bytes() == old_stats and not png.exists()
    assert leftovers(tmp_path) == []


def test_outputs_are_replaced_when_all_are_written(cornell, tmp_path):
    out, png, stats = tmp_path / "frame#1.exr", tmp_path / "out.png", tmp_path / "s.json"
    previous(out), previous(stats)
    r = run("render", str(cornell), "-o", str(out), "-o", str(png), "--stats", str(stats), *QUICK)
    assert r.returncode == 0, r.stdout + r.stderr
    assert image_size(out) == image_size(png) == (8, 8)
    doc = json.loads(stats.read_text())
    assert doc["outputs"] == [str(out), str(png)] and doc["spp"] == 1
    assert leftovers(tmp_path) == []


def test_output_through_a_symlink_writes_the_file_it_points_to(cornell, tmp_path):
    (tmp_path / "renders").mkdir()
    target = tmp_path / "renders" / "final.exr"
    previous(target)
    link = tmp_path / "latest.exr"
    link.symlink_to(target)
    r = run("render", str(cornell), "-o", str(link), *QUICK)
    assert r.returncode == 0, r.stdout + r.stderr
    assert link.is_symlink() and image_size(target) == (8, 8)


# --------------------------------------------------------------------------- the render result

RENAMED = """
import sys, bpy
sys.path.insert(0, {repo!r})
import addon
addon.register()
bpy.ops.wm.open_mainfile(filepath={src!r}, load_ui=False)
scene = bpy.context.scene
scene.render.engine = "DUALITY"
scene.duality.samples = 1
scene.render.resolution_x = scene.render.resolution_y = 4
bpy.ops.render.render()
img = next(i for i in bpy.data.images if i.type == "RENDER_RESULT")
img.name = "render1"
img.use_fake_user = True
bpy.ops.wm.save_as_mainfile(filepath={dst!r})
print("BUILT")
"""


def test_second_output_of_a_file_with_a_renamed_render_result(cornell, tmp_path):
    scene = tmp_path / "renamed.blend"
    code = RENAMED.format(repo=REPO, src=str(cornell), dst=str(scene))
    b = subprocess.run([PY, "-c", code], cwd=str(tmp_path), capture_output=True, text=True, timeout=300)
    assert "BUILT" in b.stdout, b.stdout + b.stderr
    exr, png = tmp_path / "a.exr", tmp_path / "a.png"
    r = run("render", str(scene), "-o", str(exr), "-o", str(png), *QUICK)
    assert r.returncode == 0, r.stdout + r.stderr
    assert image_size(exr) == image_size(png) == (8, 8)


# --------------------------------------------------------------------------- Ctrl-C

def start(*args, driver=None):
    cmd = [PY, "-c", DRIVER, driver] if driver else [PY, "-m", "addon.cli"]
    return subprocess.Popen(cmd + list(args), cwd=REPO, env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for_line(proc, word, limit=300):
    t0 = time.monotonic()
    seen = []
    while time.monotonic() - t0 < limit:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if word in line:
            return
    proc.kill()
    pytest.fail(f"no {word!r} on stderr: {''.join(seen)}")


def test_ctrl_c_mid_render_cancels_and_keeps_the_previous_files(cornell, tmp_path):
    out, png, stats = tmp_path / "out.exr", tmp_path / "new.png", tmp_path / "s.json"
    old = previous(out)
    p = start("render", str(cornell), "-o", str(out), "-o", str(png), "--stats", str(stats),
              "--samples", "100000", "--resolution", "32x32", "--threads", "1", driver="announce")
    wait_for_line(p, "RENDERING")
    time.sleep(1.0)                       # into the sampling (the export polls cancel too)
    p.send_signal(signal.SIGINT)
    so, se = p.communicate(timeout=300)
    assert p.returncode == 130, so + se
    assert se.strip().splitlines()[-1] == "duality render: interrupted", se
    assert "Traceback" not in se and "wrote" not in so, so + se
    assert out.read_bytes() == old and not png.exists() and not stats.exists()
    assert leftovers(tmp_path) == []


def test_ctrl_c_leaves_nothing_set_for_the_next_render_in_the_process(cornell, tmp_path):
    r = run_driver("interrupt-then-render", "render", str(cornell), "-o", str(tmp_path / "out.exr"), *QUICK)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "RESULT 130 False True" in r.stderr, r.stderr


def _bpy_loading(pid) -> bool:
    try:
        with open(f"/proc/{pid}/maps") as f:
            return "/bpy/" in f.read()
    except OSError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc to see bpy load")
def test_ctrl_c_while_bpy_imports_exits_130_without_rendering(cornell, tmp_path):
    out = tmp_path / "out.exr"
    old = previous(out)
    p = start("render", str(cornell), "-o", str(out), *QUICK)
    t0 = time.monotonic()
    while not _bpy_loading(p.pid) and p.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.005)
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGINT)
    so, se = p.communicate(timeout=300)
    assert p.returncode == 130, so + se
    assert se.strip().splitlines()[-1] == "duality render: interrupted", se
    assert "Traceback" not in se, se
    assert "Read blend" not in so + se, so + se          # it never opened the scene
    assert out.read_bytes() == old


# --------------------------------------------------------------------------- options

def test_resolution_under_4_pixels_is_rendered_for_real(cornell, tmp_path):
    for w, h in ((1, 1), (2, 6)):
        out, stats = tmp_path / f"{w}x{h}.exr", tmp_path / f"{w}x{h}.json"
        r = run("render", str(cornell), "-o", str(out), "--stats", str(stats), "--samples", "1",
                "--resolution", f"{w}x{h}", "--threads", "1")
        assert r.returncode == 0, r.stdout + r.stderr
        assert image_size(out) == (w, h)
        doc = json.loads(stats.read_text())
        assert doc["settings"]["resolution"] == [w, h] and doc["samples"] == w * h


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="worker processes need two threads")
def test_workers_processes_forces_processes(cornell, tmp_path):
    """One batch: 'auto' would render it in threads; asked for, processes render it."""
    out, stats = tmp_path / "out.exr", tmp_path / "s.json"
    r = run("render", str(cornell), "-o", str(out), "--stats", str(stats), "--samples", "1",
            "--resolution", "8x8", "--threads", "2", "--workers", "processes")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "render workers" not in r.stderr, r.stderr
    assert json.loads(stats.read_text())["engine_stats"]["parallel"] == "processes"
    assert "2 processes" in r.stdout, r.stdout


def test_threads_are_capped_at_the_cores_with_a_warning(cornell, tmp_path):
    cores = os.cpu_count() or 1
    out, stats = tmp_path / "out.exr", tmp_path / "s.json"
    r = run("render", str(cornell), "-o", str(out), "--stats", str(stats), "--samples", "1",
            "--resolution", "8x8", "--threads", str(cores + 50), "--workers", "threads")
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"--threads {cores + 50} is more than the {cores} cores" in r.stderr, r.stderr
    doc = json.loads(stats.read_text())
    assert doc["settings"]["threads"] == cores and doc["engine_stats"]["threads"] == cores


def test_integer_options_name_their_range():
    for opt, lo in (("--samples", 1), ("--seed", 0), ("--max-length", 1), ("--threads", 0)):
        r = run("render", "x.blend", opt, "3000000000")
        assert_clean_failure(r, 2, f"must be between {lo} and 2147483647")
    assert_clean_failure(run("render", "x.blend", "--time-limit", "inf"), 2, "finite")


def test_each_warning_is_printed_once(cornell, tmp_path):
    r = run("render", str(cornell), "-o", str(tmp_path / "out.exr"), *QUICK)
    assert r.returncode == 0, r.stdout + r.stderr
    warnings = [line for line in r.stderr.splitlines() if line.startswith("duality render: warning: ")]
    assert warnings, r.stderr                     # the file's Cycles clamping, at least
    for w in warnings:
        text = w[len("duality render: warning: "):]
        assert (r.stdout + r.stderr).count(text) == 1, (text, r.stdout)
