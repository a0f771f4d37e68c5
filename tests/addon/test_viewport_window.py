"""The rendered viewport in Blender's own window (Debian's Blender 3.4 under Xvfb, the
packaged add-on installed): what a user sees when switching a 3D view to Rendered.

One Blender session (viewport_window.py on a timer) opens cornell_box.blend, offers and
enters Rendered shading in camera view, screenshots the view at 2, 16 and 128 samples,
moves the camera and an object, goes back to Solid, renders the previews of a material,
the world and a light, and quits; this test reads its report and the screenshots."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
import uuid

import numpy as np
import pytest

import test_e2e_blender as e2e

XVFB = shutil.which("xvfb-run")
if XVFB is None:
    pytest.skip("no xvfb-run (.ci/install_blender.sh installs Debian's xvfb)", allow_module_level=True)

import OpenImageIO as oiio  # noqa: E402

SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "viewport_window.py")


def _png(path) -> np.ndarray:
    inp = oiio.ImageInput.open(path)
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    px = np.asarray(inp.read_image(0, 0, 0, 3, "float")).reshape(spec.height, spec.width, 3)
    inp.close()
    return px


def _rms(a, b) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _tagged(tag) -> list:
    """(pid, command) of the processes whose environment carries `tag`."""
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/environ", "rb") as f:
                if tag.encode() not in f.read():
                    continue
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                out.append((int(pid), f.read().replace(b"\0", b" ").decode(errors="replace")[:120]))
        except OSError:
            pass
    return out


def _left_behind(tag, wait=10.0) -> list:
    """The session's processes (Blender, its children, xvfb-run's display server) still
    there `wait` seconds after Blender quit (xvfb-run ends its server once Blender is gone)."""
    t0 = time.time()
    while _tagged(tag) and time.time() - t0 < wait:
        time.sleep(0.1)
    return _tagged(tag)


@pytest.fixture(scope="module")
def session(blender_home, tmp_path_factory):
    out = tmp_path_factory.mktemp("viewport")
    tag = f"duality-viewport-test-{uuid.uuid4().hex}"
    env = dict(os.environ, VIEWPORT_OUT=str(out), DUALITY_TEST_TAG=tag)
    for k in ("BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_RESOURCES", "BLENDER_USER_DATAFILES"):
        env[k] = os.path.join(blender_home, k.lower())
    env["XDG_CACHE_HOME"] = os.path.join(blender_home, "cache")
    for k in ("PYTHONPATH", "PYTHONHOME", "NUMBA_CACHE_DIR"):
        env.pop(k, None)
    r = subprocess.run([XVFB, "-a", "-s", "-screen 0 1024x768x24", e2e.BLENDER, e2e.CORNELL, "--python", SCRIPT],
                       env=env, capture_output=True, text=True, timeout=900)
    log = r.stdout + r.stderr
    steps = {}
    for line in log.splitlines():
        if line.startswith("VIEWPORT "):
            values = json.loads(line[len("VIEWPORT "):])
            steps[values["step"]] = values
    return steps, log, r.returncode, _left_behind(tag)


def test_the_3d_view_offers_rendered_shading_and_refines(session):
    """Rendered is in the shading menu; the view is not blank, differs from Solid, and its
    noise against a 128-sample image of the same view falls from 2 to 16 samples."""
    steps, log, _, _ = session
    assert "timeout" not in steps and "Traceback" not in log, log[-4000:]
    assert "RENDERED" in steps["start"]["shading"]
    print(f"first frame after {steps['first']['seconds']:.2f} s (resolution 1/{steps['first']['level']})")
    solid, early, late, ref = (_png(steps[k]["shot"]) for k in ("solid", "early", "late", "reference"))
    assert early.std() > 0.02                                   # an image, not a blank region
    assert _rms(early, solid) > 0.05
    assert _rms(late, ref) < 0.7 * _rms(early, ref), (_rms(early, ref), _rms(late, ref))


def test_a_camera_move_restarts_the_view(session):
    steps, log, _, _ = session
    moved = steps["moved"]
    print(f"first frame {moved['first_seconds']:.2f} s, full resolution {moved['seconds']:.2f} s after the camera moved")
    assert moved["restarts"] >= 1 and moved["spp"] < 128, log[-4000:]
    late, ref = _png(steps["late"]["shot"]), _png(steps["reference"]["shot"])
    assert _rms(_png(moved["shot"]), ref) > 3 * _rms(late, ref)


def test_a_moved_object_is_exported_again_without_reading_a_mesh(session):
    steps, log, _, _ = session
    moved = steps["object"]
    assert moved["exports"] == 1 and moved["meshes_read"] == [], log[-4000:]


def test_leaving_rendered_shading_ends_the_render_and_quitting_leaves_nothing(session):
    """Back in Solid shading the render thread is gone (reported in seconds; the bound is
    loose for a busy machine); Blender quits cleanly and no process of it is left."""
    steps, log, returncode, left = session
    gone = steps["solid_again"]
    print(f"render thread gone {gone['seconds']:.2f} s after Solid")
    assert gone["threads"] == [] and gone["seconds"] < 5.0, log[-4000:]
    assert returncode == 0, log[-4000:]
    assert left == []


@pytest.mark.parametrize("kind", ["material", "world", "light"])
def test_previews_render_with_duality(session, kind):
    """The preview Blender asks for (the Preview panel, a thumbnail) is Duality's render and
    has lit pixels."""
    steps, log, _, _ = session
    preview = steps[f"preview_{kind}"]
    assert preview["duality_previews"] >= 1, log[-4000:]
    assert preview["lit"] > 0 and preview["size"][0] > 0


def test_a_black_worlds_preview_is_black_without_an_error(session):
    """The file's black world: a preview scene with nothing in it renders black, as in
    Cycles, with no traceback."""
    steps, log, _, _ = session
    preview = steps["preview_black_world"]
    assert preview["duality_previews"] == 1 and preview["lit"] == 0, log[-4000:]
    assert "has nothing to render" not in log
