"""The render call itself: determinism, statistics, files, and clear errors for bad input."""
import threading
import tracemalloc

import numpy as np
import pytest

from core.canonical import cornell_box
from core.imageio import read_image, write_exr, write_png
from core.render import RenderSettings, render, technique_list
from core.scene import Diffuse, Environment, Material, PointLight, SceneError


def small(**kw):
    return render(cornell_box(16, 16), RenderSettings(**{"spp": 2, "max_length": 4, "batch_size": 100, **kw}))


@pytest.mark.parametrize("integrator", ["pt", "lt", "bpt"])
def test_same_seed_same_image_whatever_the_thread_count(integrator):
    a = small(integrator=integrator, seed=5, threads=1, technique_films=True)
    b = small(integrator=integrator, seed=5, threads=2, technique_films=True)
    c = small(integrator=integrator, seed=6, threads=2)
    assert np.array_equal(a.image, b.image)
    for st in a.techniques:
        assert np.array_equal(a.techniques[st], b.techniques[st])
    assert not np.array_equal(a.image, c.image)


def test_statistics_and_films_are_finite():
    r = small(integrator="bpt", technique_films=True, technique_max_length=3)
    s = r.stats
    for key in ("wall_seconds", "camera_rays", "light_rays", "shadow_rays", "embree_seconds", "samples_per_second"):
        assert s[key] > 0, key
    assert s["samples"] == 16 * 16 * 2 and r.spp == 2
    assert sorted(r.techniques) == sorted(technique_list(3)) == sorted(r.unweighted)
    assert all(np.isfinite(img).all() for img in [r.image, *r.techniques.values(), *r.unweighted.values()])
    assert r.image.shape == (16, 16, 3) and r.image.dtype == np.float32


def test_exr_layers_and_png(tmp_path):
    r = small(integrator="bpt", technique_films=True, technique_max_length=2)
    exr, png = tmp_path / "x.exr", tmp_path / "x.png"
    write_exr(str(exr), r)
    write_png(str(png), r.image)
    ch = read_image(str(exr))
    assert {"R", "G", "B", "s1_t2.R", "s0_t3.G", "s2_t1_unweighted.B"} <= set(ch)
    np.testing.assert_allclose(ch["R"], r.image[:, :, 0])
    np.testing.assert_allclose(ch["s1_t2.G"], r.techniques[(1, 2)][:, :, 1])
    assert read_image(str(png))["R"].shape == (16, 16)


def test_progress_and_cancel():
    seen = []
    r = render(cornell_box(16, 16), RenderSettings(spp=8, batch_size=256), progress=lambda p: seen.append(p.samples_done),
               cancel=lambda: len(seen) >= 3)
    assert r.cancelled and seen == sorted(seen) and len(seen) == 3
    assert np.isfinite(r.image).all() and r.spp < 8


def test_time_limit_stops_at_a_pass_boundary():
    r = render(cornell_box(16, 16), RenderSettings(spp=10000, time_limit=0.5, batch_size=128))
    assert r.spp == int(r.spp) and 1 <= r.spp < 10000 and not r.cancelled


def bad(scene_edit, match):
    scene = cornell_box(8, 8)
    scene_edit(scene)
    with pytest.raises(SceneError, match=match):
        render(scene, RenderSettings(spp=1))


def test_bad_input_names_what_and_where():
    def nan_vertex(s):
        s.meshes[0].positions[0, 0] = np.nan
    bad(nan_vertex, "mesh 'floor'.*NaN")
    bad(lambda s: setattr(s.meshes[1], "indices", np.array([[0, 1, 99]])), "mesh 'ceiling'.*out of range")
    bad(lambda s: setattr(s.meshes[2], "material", 7), "mesh 'back'.*material index")
    bad(lambda s: s.materials.append(Material("bogus", Diffuse((1, -1, 0)))), "material 'bogus'.*negative")
    bad(lambda s: s.lights.append(PointLight((0, 0, 0), (1, 1, np.inf), "hot")), "light 'hot'")
    bad(lambda s: setattr(s, "camera", None), "no camera")
    bad(lambda s: setattr(s.camera, "crop", (0, 0, 99, 4)), "crop")
    with pytest.raises(SceneError, match="integrator"):
        render(cornell_box(8, 8), RenderSettings(integrator="mlt"))
    with pytest.raises(SceneError, match="spp"):
        render(cornell_box(8, 8), RenderSettings(spp=0))


def test_scene_without_light_warns_and_is_black():
    scene = cornell_box(8, 8)
    scene.lights = []
    r = render(scene, RenderSettings(spp=1))
    assert r.warnings and "no light" in r.warnings[0]
    assert not r.image.any()


@pytest.mark.parametrize("technique_films, unweighted", [(False, False), (True, False), (True, True)])
def test_the_memory_estimate_is_what_a_render_allocates(technique_films, unweighted):
    """estimate_bytes against the peak tracemalloc sees in a render (films, result images);
    a small batch keeps the rendering's own arrays out of the count."""
    from core.prepared import PreparedScene
    from core.render import estimate_bytes
    prep = PreparedScene(cornell_box(160, 120))
    s = RenderSettings(integrator="bpt", spp=1, batch_size=128, threads=1, max_length=4, technique_films=technique_films,
                       technique_unweighted=unweighted, technique_max_length=4, alpha=True)
    render(prep, s)                       # the first render compiles and caches what it may
    for t in threading.enumerate():       # earlier renders' workers settling in the background
        if t.name.startswith("duality"):
            t.join(timeout=60)
    tracemalloc.start()
    try:
        render(prep, s)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert 0.8 < peak / estimate_bytes(s, 160, 120) < 1.2, (peak, estimate_bytes(s, 160, 120))


def test_a_render_bigger_than_the_memory_is_refused_at_once(monkeypatch):
    """7680x4320 with technique passes (~30 GB of films) on a machine with 8 GB free: a clear
    error naming the estimate and what to turn off, before anything is allocated."""
    import core.render as core_render
    from core.render import estimate_bytes
    monkeypatch.setattr(core_render, "available_memory", lambda: 8 * 2 ** 30)
    s = RenderSettings(spp=1, technique_films=True, technique_unweighted=True, technique_max_length=4)
    need = estimate_bytes(s, 7680, 4320)
    assert 25 * 2 ** 30 < need < 40 * 2 ** 30
    tracemalloc.start()
    try:
        with pytest.raises(SceneError) as err:
            render(cornell_box(7680, 4320), s)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    msg = str(err.value)
    assert f"{need / 2 ** 30:.1f} GB" in msg and "8.0 GB is available" in msg and "7680x4320" in msg, msg
    assert "technique_films" in msg and "technique_unweighted" in msg and "technique_max_length" in msg, msg
    assert peak < 20 * 2 ** 20, peak
    # what this machine has, whatever it is, does not hold a film of 10^12 pixels
    monkeypatch.undo()
    with pytest.raises(SceneError, match="not enough memory"):
        render(cornell_box(1_000_000, 1_000_000), RenderSettings(spp=1))


def test_threads_0_means_every_core(monkeypatch):
    from core import render as render_mod
    monkeypatch.setattr(render_mod.os, "cpu_count", lambda: 16)
    assert render_mod.worker_count(0) == (16, 16)
    assert render_mod.worker_count(3) == (3, 16)
    assert render_mod.worker_count(40) == (16, 16)


def _moved(scene, k, offset):
    from dataclasses import replace
    shift = np.eye(4)
    shift[:3, 3] = offset
    meshes = list(scene.meshes)
    m = meshes[k]
    meshes[k] = replace(m, transform=shift if m.transform is None else shift @ m.transform)
    return replace(scene, meshes=meshes)


def test_a_moved_part_moves_in_embree_and_renders_as_a_scene_prepared_anew():
    """A reusable scene whose objects moved (the same triangle counts) moves their Embree
    geometry and copies the other parts' tables: its tables, box and image are those of
    the moved scene prepared from nothing, for a block, then the light, then both; the
    scene it reused hands Embree over."""
    from dataclasses import replace
    from core.prepared import PreparedScene
    from core.scene import RectLight
    scene = cornell_box(24, 24)
    settings = RenderSettings(integrator="bpt", seed=3, spp=2, max_length=4, batch_size=100)
    before = render(PreparedScene(scene), settings).image
    prep = PreparedScene(scene, reusable=True)
    assert prep.accel.movable
    block = _moved(scene, 5, (0.05, 0.0, 0.02))
    light = next(l for l in scene.lights if isinstance(l, RectLight))
    lit = replace(block, lights=[replace(light, corner=np.asarray(light.corner) + (0.03, 0.0, 0.0))
                                 if l is light else l for l in scene.lights])
    both = _moved(lit, 6, (-0.04, 0.0, 0.0))
    for edited in (block, lit, both):
        old, prep = prep, PreparedScene(edited, reuse=prep, reusable=True)
        assert prep.accel_reused and prep.accel_moved and old.accel is None
        fresh = PreparedScene(edited, reusable=True)
        for name in ("p0", "e1", "e2", "ng", "area", "tri_bound", "vn", "part_lo", "part_hi"):
            assert np.array_equal(getattr(prep, name), getattr(fresh, name)), name
        assert all(np.array_equal(a, b) for a, b in zip(prep.bounds, fresh.bounds))
        image = render(prep, settings).image
        assert np.array_equal(image, render(fresh, settings).image)
        # Embree's two-level scene finds the hits its one-level scene finds, bit for bit
        assert np.array_equal(image, render(PreparedScene(edited), settings).image)
        assert not np.allclose(image, before)


def test_a_move_in_an_embree_scene_that_cannot_move_builds_it_anew(monkeypatch):
    """Where Embree's scene is not movable (its handle out of reach, or the scene reused
    was not made reusable), a moved object builds Embree anew of every triangle and renders
    as the scene prepared from nothing."""
    from dataclasses import replace
    from core import accel
    from core.prepared import PreparedScene
    scene = cornell_box(24, 24)
    settings = RenderSettings(integrator="pt", seed=3, spp=2, max_length=4, batch_size=100)
    grown = replace(scene, meshes=list(scene.meshes) + [scene.meshes[0]])
    plain = PreparedScene(grown, reuse=PreparedScene(scene, reusable=True))     # reusable=False: not movable
    assert not plain.accel.movable
    moved = _moved(grown, 5, (0.05, 0.0, 0.0))
    prep = PreparedScene(moved, reuse=plain)
    assert not prep.accel_reused
    assert np.array_equal(render(prep, settings).image, render(PreparedScene(moved), settings).image)
    monkeypatch.setattr(accel, "_movable_scene", lambda scene, device: None)
    first = PreparedScene(scene, reusable=True)
    assert not first.accel.movable
    prep = PreparedScene(_moved(scene, 5, (0.05, 0.0, 0.0)), reuse=first, reusable=True)
    assert not prep.accel_reused
    assert np.array_equal(render(prep, settings).image,
                          render(PreparedScene(_moved(scene, 5, (0.05, 0.0, 0.0))), settings).image)


def test_a_refused_edit_leaves_no_stale_rows_behind():
    """An edit refused while its rows are written (an object moved beyond the coordinates
    Duality supports) leaves nothing half made: the next scene, the object back where it
    was, is the one prepared from nothing."""
    from core.prepared import PreparedScene
    scene = cornell_box(24, 24)
    first = PreparedScene(scene, reusable=True)
    half = _moved(_moved(scene, 2, (0.0, 0.0, 0.05)), 5, (3e7, 0.0, 0.0))     # part 2 is written first
    with pytest.raises(SceneError, match="short_block"):
        PreparedScene(half, reuse=first, reusable=True)
    again = PreparedScene(scene, reuse=first, reusable=True)
    fresh = PreparedScene(scene, reusable=True)
    for name in ("p0", "e1", "e2", "ng", "tri_bound", "part_lo", "part_hi"):
        assert np.array_equal(getattr(again, name), getattr(fresh, name)), name


def test_a_reused_scene_keeps_the_light_tables_of_the_same_lights():
    """A moved object keeps the tables of lights that did not change (an environment
    image's); a changed light makes them anew; both render as scenes prepared anew."""
    from dataclasses import replace
    from core.prepared import PreparedScene
    img = np.random.default_rng(2).random((16, 32, 3)).astype(np.float32)
    scene = cornell_box(24, 24)
    scene = replace(scene, lights=list(scene.lights) + [Environment(image=img, strength=2.0)])
    settings = RenderSettings(integrator="bpt", seed=3, spp=2, max_length=4, batch_size=100)
    first = PreparedScene(scene, reusable=True)
    moved = _moved(scene, 5, (0.05, 0.0, 0.0))
    prep = PreparedScene(moved, reuse=first, reusable=True)
    assert prep.emitters.rows is first.emitters.rows
    assert np.array_equal(render(prep, settings).image, render(PreparedScene(moved, reusable=True), settings).image)
    brighter = replace(moved, lights=list(moved.lights[:-1]) + [replace(moved.lights[-1], strength=3.0)])
    again = PreparedScene(brighter, reuse=prep, reusable=True)
    assert again.emitters.rows is not prep.emitters.rows
    assert np.array_equal(render(again, settings).image, render(PreparedScene(brighter, reusable=True), settings).image)


def test_a_prepared_scene_keeps_embree_for_the_same_triangles_and_sees_through_another_camera():
    """PreparedScene(reuse=...) keeps the Embree scenes when the triangles are the same
    (a material edit) and builds new ones when a part's triangle count changed; with_camera
    renders the image a scene prepared for that camera renders, and refuses a camera
    outside the scene's box."""
    from dataclasses import replace
    from core.prepared import PreparedScene
    scene = cornell_box(24, 24)
    first = PreparedScene(scene, reusable=True)
    recoloured = replace(scene, materials=[replace(m, bsdf=Diffuse((0.2, 0.3, 0.4))) if i == 0 else m
                                           for i, m in enumerate(scene.materials)])
    kept = PreparedScene(recoloured, reuse=first, reusable=True)
    assert kept.accel_reused and not kept.accel_moved and kept.accel is first.accel
    grown = replace(scene, meshes=list(scene.meshes) + [scene.meshes[0]])
    rebuilt = PreparedScene(grown, reuse=kept, reusable=True)
    assert not rebuilt.accel_reused and rebuilt.accel is not first.accel
    assert not PreparedScene(scene).accel_reused

    cam = replace(scene.camera, position=np.asarray(scene.camera.position) * 0.9)
    settings = dict(integrator="bpt", seed=3, spp=2, max_length=4, batch_size=100)
    seen = render(first.with_camera(cam), RenderSettings(**settings)).image
    fresh = render(PreparedScene(replace(scene, camera=cam)), RenderSettings(**settings)).image
    assert np.array_equal(seen, fresh)
    # a camera outside the scene's box grows it (with a light at infinity, whose paths start
    # around the box, the emitters follow): the image of a scene prepared for that camera
    outside = replace(scene.camera, position=np.asarray(scene.camera.position) * (1, 1, 2))   # twice as far back
    assert outside.position[2] < first.bounds[0][2]
    for lit in (scene, replace(scene, lights=list(scene.lights) + [Environment(color=(0.2, 0.3, 0.4))])):
        prepared = PreparedScene(lit, reusable=True)
        seen = render(prepared.with_camera(outside), RenderSettings(**settings)).image
        fresh = render(PreparedScene(replace(lit, camera=outside)), RenderSettings(**settings)).image
        assert np.array_equal(seen, fresh) and seen.mean() > 0
        assert np.array_equal(prepared.bounds[1], PreparedScene(lit).bounds[1])     # its own box kept
    # an orthographic camera far out (a free orthographic view's film plane) sees the scene
    # as one prepared for it, which leaves it out of its box
    from core.scene import OrthographicCamera
    c = scene.camera
    back = np.asarray(c.position) - (np.asarray(c.look_at) - np.asarray(c.position)) * 200.0
    ortho = OrthographicCamera(position=back, look_at=c.look_at, up=c.up, width=24, height=24, ortho_scale=2.0)
    seen = render(first.with_camera(ortho), RenderSettings(**settings)).image
    fresh_prep = PreparedScene(replace(scene, camera=ortho))
    assert np.array_equal(seen, render(fresh_prep, RenderSettings(**settings)).image) and seen.mean() > 0
