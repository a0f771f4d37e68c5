"""Technique passes whatever engine a .blend was saved with (EEVEE, as Blender's factory
startup; Cycles): `duality render --technique-passes` writes every s{s}_t{t} (and _unweighted)
layer and the weighted ones add up to Combined; in Blender, the compositor's Render Layers node
offers exactly the passes of the settings (every integrator, pass length, with and without
unweighted). Blender 3.4's `blender -b FILE -E DUALITY` is in test_lifecycle_blender.py."""
from __future__ import annotations

import importlib.util
import itertools
import os
import subprocess
import sys

import pytest

if importlib.util.find_spec("bpy") is None:
    pytest.skip("the bpy module is not installed", allow_module_level=True)

from other_engine_scenes import BUILD, assert_layers_sum_to_combined, expected  # noqa: E402
from test_cli import exr_layers  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable

ENGINES = {"eevee": "FACTORY", "cycles": "CYCLES"}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """{'eevee': path, 'cycles': path}, saved by bpy without the add-on."""
    d = tmp_path_factory.mktemp("saved_with_other_engines")
    out = {}
    for name, engine in ENGINES.items():
        path = str(d / f"{name}.blend")
        r = subprocess.run([PY, "-c", BUILD, "--", "reset", engine, path], capture_output=True, text=True,
                           timeout=300)
        assert "SAVED" in r.stdout and os.path.isfile(path), r.stdout + r.stderr
        assert ("SAVED CYCLES" if engine == "CYCLES" else "SAVED BLENDER_EEVEE") in r.stdout, r.stdout
        out[name] = path
    return out


@pytest.mark.parametrize("name", sorted(ENGINES))
@pytest.mark.parametrize("integrator, length, unweighted", [("pt", 2, True), ("lt", 3, False), ("bpt", 3, True)])
def test_cli_writes_every_technique_layer(saved, tmp_path, name, integrator, length, unweighted):
    out = tmp_path / "out.exr"
    r = subprocess.run(
        [PY, "-m", "addon.cli", "render", saved[name], "--technique-passes", "--integrator", integrator,
         "--max-length", str(length), "--technique-max-length", str(length),
         "--unweighted" if unweighted else "--no-unweighted", "--samples", "2", "--workers", "threads",
         "--output", str(out)],
        cwd=REPO, env=dict(os.environ, PYTHONPATH=REPO), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert_layers_sum_to_combined(exr_layers(str(out)), integrator, length, unweighted)


def _render_layer_outputs(bpy, scene) -> set:
    """The passes the compositor's Render Layers node offers (Blender 5: a compositing node
    group; before: the scene's node tree)."""
    if hasattr(scene, "compositing_node_group"):
        tree = scene.compositing_node_group or bpy.data.node_groups.new("Compositing", "CompositorNodeTree")
        scene.compositing_node_group = tree
    else:
        scene.use_nodes = True
        tree = scene.node_tree
    node = next((n for n in tree.nodes if n.bl_idname == "CompositorNodeRLayers"), None)
    node = node or tree.nodes.new("CompositorNodeRLayers")
    if node.scene != scene:
        node.scene = scene
    return {o.name for o in node.outputs if o.enabled} - {"Image", "Alpha"}


@pytest.mark.parametrize("name", sorted(ENGINES))
def test_blender_offers_and_renders_the_passes_of_every_setting(duality, saved, tmp_path, name):
    """In Blender (the bpy module, as the UI does it): open the file, pick Duality, change the
    pass settings; the Render Layers node follows each change and the render holds the passes."""
    import bpy
    bpy.ops.wm.open_mainfile(filepath=saved[name], load_ui=False)
    scene = bpy.context.scene
    scene.render.engine = "DUALITY"
    d = scene.duality
    d.samples, d.threads, d.parallel, d.max_length = 1, 1, "THREADS", 4
    d.technique_passes = True
    exr = str(tmp_path / "pass.exr")
    scene.render.filepath = exr
    im = scene.render.image_settings
    if hasattr(im, "media_type"):
        im.media_type = "MULTI_LAYER_IMAGE"
    im.file_format = "OPEN_EXR_MULTILAYER"
    im.color_depth = "32"
    for integrator, length, unweighted in itertools.product(("PT", "LT", "BPT"), (1, 2, 3, 4), (False, True)):
        d.integrator, d.technique_max_length, d.technique_unweighted = integrator, length, unweighted
        want = expected(integrator, length, unweighted)
        assert _render_layer_outputs(bpy, scene) == want, (integrator, length, unweighted)
        bpy.ops.render.render(write_still=True)
        layers = exr_layers(exr)
        assert set(layers) == {"Combined"} | want, (integrator, length, unweighted, sorted(layers))
    d.technique_passes = False
    assert _render_layer_outputs(bpy, scene) == set()


def test_pass_settings_of_a_scene_other_than_the_context_one_refresh_its_passes(duality):
    """Settings changed on a scene that is not the context's (a script, `--scene-name`): that
    scene's view layers are asked for their passes again, not the context's."""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    other = bpy.data.scenes.new("Other")
    assert bpy.context.scene != other
    other.render.engine = "DUALITY"
    other.duality.technique_passes = True
    assert _render_layer_outputs(bpy, other) == expected("BPT", 4, False)
    other.duality.integrator, other.duality.technique_max_length = "PT", 2
    assert _render_layer_outputs(bpy, other) == expected("PT", 2, False)
