"""Renders the README's figures into docs/ (PNG) from the blend_scenes/*.blend files.

    .venv/bin/python docs/make_figures.py            # all figures, 3-6 minutes on 2 cores (half of it figure 4)
    .venv/bin/python docs/make_figures.py --quick    # tiny sizes and samples: checks the script
    .venv/bin/python docs/make_figures.py --only 1 3 # some of them

Every scene is read the way the add-on reads it: the .blend is opened with the bpy module
and the evaluated depsgraph goes through addon.export.export_scene (the exporter of the
engine) to a core Scene, which core.render.render renders with settings chosen here (the
figures need technique films, restricted integrators and progress snapshots that a .blend
cannot ask for). Times are core render wall-clock seconds (BVH build excluded) on the
machine that ran the script; docs/figures.json keeps them, docs/figures.md holds the
captions (copied into the README's Figures section).

Figures
  1. fig1_pt_lt_bpt.png      glass_caustic: PT | LT | BPT at equal samples, and a zoom into the
     caustic at a lower exposure.
  2. fig2_pyramid_{weighted,unweighted}.png   cornell_box: techniques (s, t), one row per
     path length k = s + t - 1 (Veach's figure 10.3).
  3. fig3_mis.png            veach_mis, direct lighting (paths of 2 edges) with path tracing:
     BSDF sampling only (technique s = 0 unweighted), light sampling only (s = 1 unweighted),
     balance and power heuristic.
  4. fig4_convergence.png    relative RMSE against a long BPT reference vs wall time, PT and
     BPT, on glass_caustic, lamp_room and cornell_box.
  5. fig5_technique_map.png  per pixel, the technique with the largest MIS-weighted
     contribution (BPT), colour-coded: glass_caustic, cornell_box, lamp_room, dof_caustic.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
if REPO not in sys.path:
    sys.path.insert(0, REPO)

import numpy as np  # noqa: E402

import matplotlib  # noqa: E402
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter  # noqa: E402

SCENES = os.path.join(REPO, "blend_scenes")

# (full, quick) sizes: image widths, samples per pixel, seconds
FULL = dict(w1=384, spp1=32, w2=160, spp2=64, w3=384, spp3=32, w4=96, ref4=1024, t4=12.0, w5=256, spp5=16, seed=1)
QUICK = dict(w1=48, spp1=2, w2=32, spp2=2, w3=48, spp3=2, w4=24, ref4=8, t4=0.5, w5=32, spp5=2, seed=1)


# ----------------------------------------------------------------------------- scenes and renders

_exports = {}


def load(name: str, width: int):
    """The core Scene of blend_scenes/NAME.blend at `width` pixels (height by the file's
    aspect), exported by the add-on's exporter, and its export warnings."""
    key = (name, width)
    if key not in _exports:
        import bpy
        import addon
        if not hasattr(bpy.types.Scene, "duality"):
            addon.register()
        from addon.export import export_scene
        bpy.ops.wm.open_mainfile(filepath=os.path.join(SCENES, name + ".blend"))
        sc = bpy.context.scene
        r = sc.render
        aspect = r.resolution_y / r.resolution_x
        r.resolution_x, r.resolution_y, r.resolution_percentage = width, max(1, round(width * aspect)), 100
        ex = export_scene(bpy.context.evaluated_depsgraph_get())
        for w in ex.warnings:
            print(f"  [{name}] {w}")
        _exports[key] = ex
    return _exports[key].scene, _exports[key].warnings


_prepared = {}


def prepared(name, width):
    from core.prepared import PreparedScene
    key = (name, width)
    if key not in _prepared:
        _prepared[key] = PreparedScene(load(name, width)[0])
    return _prepared[key]


def run(name, width, log, label, progress=None, **settings):
    """core.render of a scene with RenderSettings(**settings); logs time and samples."""
    from core.render import RenderSettings, render
    s = RenderSettings(**settings)
    res = render(prepared(name, width), s, progress=progress)
    st = res.stats
    entry = dict(scene=name, integrator=s.integrator, spp=round(res.spp, 2), seconds=round(st["wall_seconds"], 2),
                 width=res.image.shape[1], height=res.image.shape[0], max_length=s.max_length, mis=s.mis)
    log.setdefault(label, []).append(entry)
    print(f"  {label}: {name} {s.integrator} {res.spp:g} spp {st['wall_seconds']:.1f} s")
    return res


def luminance(img):
    return img @ np.array([0.2126, 0.7152, 0.0722])


def exposure_scale(img, pct=99.0):
    """A linear scale putting the `pct` percentile of luminance at 0.9 (white)."""
    lum = luminance(img)
    v = np.percentile(lum[lum > 0], pct) if np.any(lum > 0) else 1.0
    return 0.9 / v if v > 0 else 1.0


def to_srgb(img, scale=1.0):
    from core.imageio import srgb
    return srgb(img * scale)


def fmt_s(x):
    return f"{x:.1f} s" if x < 100 else f"{x:.0f} s"


def save(fig, path):
    """The figure as a 256-colour PNG (median cut, Floyd-Steinberg dithering): noisy renders
    make true-colour PNGs of 0.4-0.6 MB; the palette version is a third of that and looks the same."""
    from PIL import Image
    fig.savefig(path, dpi=100, bbox_inches="tight", facecolor="white")
    plt.close(fig)
    im = Image.open(path).convert("RGB")
    im.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.FLOYDSTEINBERG).save(path, optimize=True)
    print(f"  wrote {os.path.relpath(path, REPO)} ({os.path.getsize(path) // 1024} KB)")


# ----------------------------------------------------------------------------- figure 1

# the caustic's neighbourhood in glass_caustic (fractions of width and height), zoomed in figure 1
CAUSTIC_CROP = (0.34, 0.66, 0.60, 0.80)


def figure1(P, out, log, store):
    name, w, spp = "glass_caustic", P["w1"], P["spp1"]
    results = {}
    for integ in ("pt", "lt", "bpt"):
        films = integ == "bpt"          # the BPT render also feeds the technique map (figure 5)
        results[integ] = run(name, w, log, "fig1", integrator=integ, spp=spp, max_length=8, seed=P["seed"],
                             technique_films=films, technique_max_length=4, technique_unweighted=False)
    store["fig1_bpt"] = results["bpt"]
    # exposure from PT's directly lit floor (the brightest thing PT can render), so the floor is
    # a light grey and the caustic, ~15 times brighter, stands out as white
    scale = exposure_scale(results["pt"].image, 99.0) * 0.6
    H, W = results["pt"].image.shape[:2]
    x0, x1, y0, y1 = (round(CAUSTIC_CROP[0] * W), round(CAUSTIC_CROP[1] * W),
                      round(CAUSTIC_CROP[2] * H), round(CAUSTIC_CROP[3] * H))
    # the zoomed crops: an exposure that resolves the caustic itself (from LT, which sees it best)
    crop_scale = exposure_scale(results["lt"].image[y0:y1, x0:x1], 99.9)
    ratio = scale / crop_scale
    aspect_full, aspect_crop = H / W, (y1 - y0) / (x1 - x0)
    fig_w = 12.0
    panel_w = fig_w / 3
    fig, axes = plt.subplots(2, 3, figsize=(fig_w, panel_w * (aspect_full + aspect_crop) + 0.4),
                             gridspec_kw=dict(height_ratios=[aspect_full, aspect_crop], wspace=0.03, hspace=0.04))
    titles = ("Path tracing (PT)", "Light tracing (LT)", "Bidirectional (BPT)")
    for j, (integ, title) in enumerate(zip(("pt", "lt", "bpt"), titles)):
        r = results[integ]
        ax = axes[0, j]
        ax.imshow(to_srgb(r.image, scale), interpolation="nearest")
        ax.add_patch(plt.Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False, ec="tab:orange", lw=1.0))
        ax.set_title(f"{title}\n{r.spp:g} spp, {fmt_s(r.stats['wall_seconds'])}", fontsize=11)
        ax.axis("off")
        ax = axes[1, j]
        ax.imshow(to_srgb(r.image[y0:y1, x0:x1], crop_scale), interpolation="nearest")
        for side in ax.spines.values():
            side.set_edgecolor("tab:orange")
        ax.set_xticks([]), ax.set_yticks([])
        if j == 0:
            ax.set_ylabel(f"zoom,\nexposure 1/{ratio:.0f}", fontsize=9)
    save(fig, os.path.join(out, "fig1_pt_lt_bpt.png"))
    t = {k: r.stats["wall_seconds"] for k, r in results.items()}
    return (f"**Figure 1.** The lecture's figure 1 (`glass_caustic.blend`: a point light above a glass sphere on a "
            f"diffuse floor, pinhole camera), {W}×{H}, {spp} samples per pixel each, paths up to 8 edges; the bottom "
            f"row zooms into the orange box at an exposure {ratio:.0f} times darker, to resolve the caustic. "
            f"PT ({fmt_s(t['pt'])}) has no caustic under the sphere: its paths run camera, floor, glass, glass, point "
            f"light, and from the floor next-event estimation cannot connect through the glass while a BSDF-sampled "
            f"ray never hits a point light. LT "
            f"({fmt_s(t['lt'])}) draws the focused caustic, but the sphere is black: a light path cannot reach the "
            f"pinhole after a specular bounce. BPT ({fmt_s(t['bpt'])}) combines the two and shows both. Only the caustic's "
            f"front part shows: the rest, right under the sphere, the camera sees through the glass, a path with "
            f"specular vertices on both sides of the diffuse one that no technique samples with a pinhole and a "
            f"point light.")


# ----------------------------------------------------------------------------- figure 2

def figure2(P, out, log, store):
    name, w, spp, K = "cornell_box", P["w2"], P["spp2"], 4
    r = run(name, w, log, "fig2", integrator="bpt", spp=spp, max_length=K, seed=P["seed"],
            technique_films=True, technique_max_length=K, technique_unweighted=True)
    store["fig2_bpt"] = r
    secs = r.stats["wall_seconds"]
    for kind, films in (("weighted", r.techniques), ("unweighted", r.unweighted)):
        half = 2 * (K + 1)
        fig = plt.figure(figsize=((K + 1) * 1.9 + 0.6, K * 2.05))
        gs = fig.add_gridspec(K, half, wspace=0.05, hspace=0.3, left=0.06, right=0.995, bottom=0.01, top=0.92)
        for k in range(1, K + 1):
            row = [(s, k + 1 - s) for s in range(k + 1)]
            # one exposure per row: the row's sum (weighted) or the light-sampling estimate (unweighted)
            ref = sum(films[st] for st in row) if kind == "weighted" else films[(1, k)]
            scale = exposure_scale(ref, 99.5)
            offset = K - k            # centre the k + 1 images: a pyramid, as in Veach's figure
            for i, (s, t) in enumerate(row):
                ax = fig.add_subplot(gs[k - 1, offset + 2 * i:offset + 2 * i + 2])
                ax.imshow(to_srgb(films[(s, t)], scale), interpolation="nearest")
                ax.set_title(f"s={s}, t={t}", fontsize=9)
                ax.axis("off")
            fig.text(0.005, 0.92 - (k - 0.5) * 0.91 / K, f"k = {k}", fontsize=11, ha="left", va="center")
        fig.suptitle(f"Cornell box: BPT techniques, {kind}. {r.spp:g} spp, {fmt_s(secs)}", fontsize=12)
        save(fig, os.path.join(out, f"fig2_pyramid_{kind}.png"))
    h = r.image.shape[0]
    return (f"**Figure 2.** The techniques of BPT on `cornell_box.blend` in the layout of Veach's figure 10.3: row k holds "
            f"the k + 1 techniques (s, t) with s + t − 1 = k (s light vertices, t camera vertices) for paths of k = 1…4 edges. "
            f"First: MIS-weighted (balance heuristic; each row adds up to the image of that path length). Second: "
            f"unweighted, each an unbiased estimate of the same image by one technique alone (s = 0: the camera path "
            f"hits the light; t = 1: light tracing). One exposure per row. Weighted, the light's own image (k = 1) goes "
            f"to s = 1, t = 1: a light-path start samples a point of the light far more densely than a camera ray that "
            f"happens to hit it; the unweighted s = 0 images are the noisiest, and the weighted ones nearly black. "
            f"{w}×{h}, {r.spp:g} spp, one BPT render of {fmt_s(secs)}.")


# ----------------------------------------------------------------------------- figure 3

def figure3(P, out, log, store):
    name, w, spp = "veach_mis", P["w3"], P["spp3"]
    # direct lighting only (2 edges), as in Veach's figure: PT's techniques are (0, 2) for the
    # camera seeing a light, and for the reflected light (0, 3) = BSDF sampling, (1, 2) = light sampling
    rb = run(name, w, log, "fig3", integrator="pt", spp=spp, max_length=2, seed=P["seed"], mis="balance",
             technique_films=True, technique_max_length=2, technique_unweighted=True)
    rp = run(name, w, log, "fig3", integrator="pt", spp=spp, max_length=2, seed=P["seed"], mis="power")
    direct = rb.unweighted.get((0, 2), 0)
    panels = [("BSDF sampling only", direct + rb.unweighted[(0, 3)], rb),
              ("Light sampling only", direct + rb.unweighted[(1, 2)], rb),
              ("MIS: balance heuristic", rb.image, rb),
              ("MIS: power heuristic", rp.image, rp)]
    # the largest light (3 % of the image) just white: the small lights and the sharp highlights
    # clip, the rough plates' wide highlights stay visible
    scale = exposure_scale(rp.image, 97.0)
    fig, axes = plt.subplots(2, 2, figsize=(9.5, 6.8), gridspec_kw=dict(wspace=0.03, hspace=0.16))
    for ax, (title, img, r) in zip(axes.ravel(), panels):
        ax.imshow(to_srgb(img, scale), interpolation="nearest")
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    save(fig, os.path.join(out, "fig3_mis.png"))
    h = rb.image.shape[0]
    return (f"**Figure 3.** Multiple importance sampling on `veach_mis.blend` (Veach's scene: plates of Blender roughness "
            f"0.05, 0.1, 0.2, 0.4 from the back, sphere lights of radius 0.0333, 0.1, 0.3, 0.9 and equal power), direct "
            f"lighting only (paths of 2 edges), path tracing, {w}×{h}, {spp} spp each. BSDF sampling only and light "
            f"sampling only are PT's unweighted techniques s = 0 and s = 1 of one balance-heuristic render "
            f"({fmt_s(rb.stats['wall_seconds'])}); the power heuristic is a second render ({fmt_s(rp.stats['wall_seconds'])}). "
            f"BSDF sampling wins on sharp plates and large lights, light sampling on rough plates and small lights; "
            f"MIS is close to the better of the two everywhere.")


# ----------------------------------------------------------------------------- figure 4

def figure4(P, out, log, store):
    w, ref_spp, budget = P["w4"], P["ref4"], P["t4"]
    names = ["glass_caustic", "lamp_room", "cornell_box"]
    curves, info = {}, {}
    for name in names:
        prep = prepared(name, w)
        n_pix = prep.camera.n_pixels
        batch = n_pix * max(1, 16384 // n_pix)
        # reference: two independent BPT halves; their difference measures the reference's
        # own variance, which is removed from the squared errors below
        halves = [run(name, w, log, "fig4_reference", integrator="bpt", spp=ref_spp // 2, max_length=8,
                      seed=1000 + i, batch_size=batch) for i in range(2)]
        ref = 0.5 * (halves[0].image + halves[1].image)
        ref_var = float(np.mean((halves[0].image.astype(np.float64) - halves[1].image) ** 2)) / 4
        mean_ref = float(ref.mean())
        info[name] = dict(ref_spp=ref_spp, ref_seconds=sum(h.stats["wall_seconds"] for h in halves))
        for integ in ("pt", "bpt"):
            pts = []

            def progress(p, pts=pts):
                img = p.film.image(p.film.combined)
                mse = float(np.mean((img.astype(np.float64) - ref) ** 2)) - ref_var
                pts.append((p.elapsed, p.spp_done, math.sqrt(max(mse, 0.0)) / mean_ref))

            r = run(name, w, log, "fig4", progress=progress, integrator=integ, spp=1 << 14, max_length=8,
                    seed=P["seed"], time_limit=budget, batch_size=batch)
            curves[(name, integ)] = pts
            info[name][integ + "_spp"] = r.spp
            # how concentrated the final error is: the share of the squared error in the 5 worst pixels
            err = ((r.image.astype(np.float64) - ref) ** 2).sum(-1).ravel()
            info[name][integ + "_top5"] = float(np.sort(err)[-5:].sum() / err.sum()) if err.sum() > 0 else 0.0
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, name in zip(axes, names):
        for integ, color in (("pt", "tab:blue"), ("bpt", "tab:red")):
            pts = np.array(curves[(name, integ)]).reshape(-1, 3)
            pts = pts[(pts[:, 0] > 0) & (pts[:, 2] > 0)]       # log axes
            ax.loglog(pts[:, 0], pts[:, 2], ".-", markersize=3, color=color, label=f"{integ.upper()} ({info[name][integ + '_spp']:g} spp)")
        # an unbiased estimator's RMSE falls as 1/sqrt(time): a guide through BPT's last point
        bpt = np.array(curves[(name, "bpt")]).reshape(-1, 3)
        last = bpt[-1]
        tt = np.array([bpt[0, 0], last[0]])
        ax.loglog(tt, last[2] * np.sqrt(last[0] / tt), "--", color="0.5", lw=1, label="∝ 1/√time")
        ax.set_title(name, fontsize=11)
        ax.set_xlabel("render time (s)")
        ax.grid(True, which="both", alpha=0.3)
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(FormatStrFormatter("%g"))
            axis.set_minor_formatter(NullFormatter())
        ax.legend(fontsize=9)
    axes[0].set_ylabel("relative RMSE")
    save(fig, os.path.join(out, "fig4_convergence.png"))
    ref_t = sum(v["ref_seconds"] for v in info.values())
    h = prepared(names[0], w).camera.height
    store["fig4_info"] = info
    finals = "; ".join(
        f"`{name}` PT {curves[(name, 'pt')][-1][2]:.2f} ({info[name]['pt_spp']:g} spp), "
        f"BPT {curves[(name, 'bpt')][-1][2]:.2f} ({info[name]['bpt_spp']:g} spp)" for name in names)

    def bpt_ahead(name):
        """Where the two curves overlap in time: the share of PT's snapshots at which BPT's
        error (interpolated in log-log) is the lower."""
        pt, bp = (np.array(curves[(name, i)]).reshape(-1, 3) for i in ("pt", "bpt"))
        pt, bp = pt[(pt[:, 0] > 0) & (pt[:, 2] > 0)], bp[(bp[:, 0] > 0) & (bp[:, 2] > 0)]
        if len(pt) == 0 or len(bp) == 0:
            return 0.0
        if len(bp) == 1:
            return float(bp[-1, 2] < pt[-1, 2])
        m = (pt[:, 0] >= bp[0, 0]) & (pt[:, 0] <= bp[-1, 0])
        if not m.any():
            return float(bp[-1, 2] < pt[-1, 2])
        e = np.exp(np.interp(np.log(pt[m, 0]), np.log(bp[:, 0]), np.log(bp[:, 2])))
        return float(np.mean(e < pt[m, 2]))

    def lead(name):
        a = bpt_ahead(name)
        return ("BPT's error is the lower at every time" if a == 1 else
                f"BPT's error is the lower {100 * a:.0f}% of the time" if a > 0 else "PT's error is the lower throughout")

    n_pix_4 = prepared("lamp_room", w).camera.n_pixels
    ratio_cb = info["cornell_box"]["pt_spp"] / max(info["cornell_box"]["bpt_spp"], 1e-9)
    return (f"**Figure 4.** Convergence: relative RMSE (RMS error over the mean of the reference) against render wall "
            f"time for PT and BPT, {w} pixels wide, paths up to 8 edges, {fmt_s(budget)} each, one run per curve "
            f"(the dashed line is the 1/√time slope of an unbiased estimator, through BPT's last point). The "
            f"reference is BPT with {ref_spp} spp in two independent halves ({fmt_s(ref_t)} for the three scenes); "
            f"the halves' difference estimates the reference's own variance, which is subtracted from the squared "
            f"error. At the end: {finals}. PT on `glass_caustic` does not converge: it has no technique for the "
            f"caustic of a point light seen through glass, so its error stays put however long it runs. In "
            f"`lamp_room` most visible surfaces are lit only indirectly, through the patches the shade lets the "
            f"light reach; {lead('lamp_room')}, but both curves jump: a pixel of the glass sphere shows the bulb "
            f"through the glass (camera, glass, glass, bulb: a path only the technique s = 0 samples, in PT as in "
            f"BPT), and a rare hit of that small, bright image moves the error of the whole image (at the end the 5 "
            f"worst of the {n_pix_4} pixels hold {100 * info['lamp_room']['bpt_top5']:.0f}% of BPT's squared error "
            f"and {100 * info['lamp_room']['pt_top5']:.0f}% of PT's). On the Cornell "
            f"box PT makes {ratio_cb:.1f} times more samples in the same time; {lead('cornell_box')}.")


# ----------------------------------------------------------------------------- figure 5

def box3(img):
    """A 3 x 3 box filter (edge pixels averaged over their in-image neighbours)."""
    pad = np.pad(img, 1, mode="edge")
    H, W = img.shape
    return sum(pad[i:i + H, j:j + W] for i in range(3) for j in range(3)) / 9.0


def technique_map(r, K):
    """(H, W) index into the technique list of the largest weighted luminance (each film
    box-filtered 3 x 3 first, so that one noisy sample does not decide a pixel), -1 where black."""
    sts = sorted(r.techniques, key=lambda st: (st[0] + st[1], st[0]))
    sts = [st for st in sts if st[0] + st[1] - 1 <= K]
    lum = np.stack([box3(luminance(r.techniques[st])) for st in sts], -1)
    idx = np.argmax(lum, -1)
    idx[lum.max(-1) <= 0] = -1
    return sts, idx


# Kelly's colours of maximum contrast (without white and black), in his order: consecutive
# colours differ most, so the techniques that occur get the most distinct ones
KELLY = ["#F3C300", "#875692", "#F38400", "#A1CAF1", "#BE0032", "#C2B280", "#848482", "#008856", "#E68FAC",
         "#0067A5", "#F99379", "#604E97", "#F6A600", "#B3446C", "#DCD300", "#882D17", "#8DB600", "#654522",
         "#E25822", "#2B3D26"]


def figure5(P, out, log, store):
    K = 4
    panels = []
    if "fig1_bpt" in store:
        panels.append(("glass_caustic", store["fig1_bpt"]))
    else:
        panels.append(("glass_caustic", run("glass_caustic", P["w1"], log, "fig5", integrator="bpt", spp=P["spp1"],
                                            max_length=8, seed=P["seed"], technique_films=True,
                                            technique_max_length=K, technique_unweighted=False)))
    if "fig2_bpt" in store:
        panels.append(("cornell_box", store["fig2_bpt"]))
    else:
        panels.append(("cornell_box", run("cornell_box", P["w2"], log, "fig5", integrator="bpt", spp=P["spp2"],
                                          max_length=4, seed=P["seed"], technique_films=True,
                                          technique_max_length=K, technique_unweighted=False)))
    panels.append(("lamp_room", run("lamp_room", P["w5"], log, "fig5", integrator="bpt", spp=P["spp5"],
                                    max_length=8, seed=P["seed"], technique_films=True,
                                    technique_max_length=K, technique_unweighted=False)))
    dof_scene, _ = load("dof_caustic", P["w1"])
    lens = type(dof_scene.camera).__name__ == "ThinLensCamera"
    t0_share = None
    if lens:                    # the thin lens is hittable: BPT's techniques t = 0 join in
        rd = run("dof_caustic", P["w1"], log, "fig5", integrator="bpt", spp=P["spp1"], max_length=8,
                 seed=P["seed"], technique_films=True, technique_max_length=K, technique_unweighted=False)
        panels.append(("dof_caustic", rd))
        lum_all = sum(luminance(f).sum() for st, f in rd.techniques.items())
        lum_t0 = sum(luminance(f).sum() for st, f in rd.techniques.items() if st[1] == 0)
        t0_share = lum_t0 / lum_all if lum_all > 0 else 0.0
    maps = [(name, r) + technique_map(r, K) for name, r in panels]
    used = sorted({sts[i] for _, _, sts, idx in maps for i in np.unique(idx) if i >= 0},
                  key=lambda st: (st[0] + st[1], st[0]))
    # the techniques covering most pixels get the first (most distinct) colours
    counts = {st: 0 for st in used}
    for _, _, sts, idx in maps:
        for i, st in enumerate(sts):
            if st in counts:
                counts[st] += int((idx == i).sum())
    by_count = sorted(used, key=lambda st: -counts[st])
    colors = {st: matplotlib.colors.to_rgb(KELLY[i % len(KELLY)]) for i, st in enumerate(by_count)}
    fig, axes = plt.subplots(len(panels), 2, figsize=(8.4, 2.95 * len(panels)),
                             gridspec_kw=dict(wspace=0.04, hspace=0.15))
    for j, (name, r, sts, idx) in enumerate(maps):
        rgb = np.zeros(idx.shape + (3,))
        for i, st in enumerate(sts):
            if st in colors:
                rgb[idx == i] = colors[st]
        axes[j, 0].imshow(to_srgb(r.image, exposure_scale(r.image)), interpolation="nearest")
        axes[j, 0].set_title(f"{name}: BPT, {r.image.shape[1]}×{r.image.shape[0]}, {r.spp:g} spp, "
                             f"{fmt_s(r.stats['wall_seconds'])}", fontsize=9)
        axes[j, 1].imshow(rgb, interpolation="nearest")
        axes[j, 1].set_title("technique with the largest weighted contribution", fontsize=9)
        for a in axes[j]:
            a.axis("off")
    handles = [Patch(color=colors[st], label=f"s={st[0]}, t={st[1]}  (k={st[0] + st[1] - 1})") for st in used]
    handles.append(Patch(facecolor="black", label=f"none (no path of ≤ {K} edges)"))
    fig.legend(handles=handles, loc="center left", ncol=1, fontsize=9, frameon=False, bbox_to_anchor=(0.91, 0.5),
               title="technique (s, t)\npath length k", title_fontsize=9)
    save(fig, os.path.join(out, "fig5_technique_map.png"))
    store["fig5_counts"] = {f"{st[0]},{st[1]}": counts[st] for st in used}
    _, _, lsts, lidx = next(m for m in maps if m[0] == "lamp_room")
    shares = sorted(((float((lidx == i).mean()), st) for i, st in enumerate(lsts)), reverse=True)[:3]
    lamp_top = ", ".join(f"s = {st[0]}, t = {st[1]}: {100 * f:.0f}%" for f, st in shares)
    desc = ", ".join(f"{name} {r.image.shape[1]}×{r.image.shape[0]} {r.spp:g} spp {fmt_s(r.stats['wall_seconds'])}"
                     for name, r in panels)
    dof_note = (f" Through the thin lens of `dof_caustic.blend` (f/0.1) BPT adds the techniques t = 0 (a light "
                f"path hits the lens); they carry {100 * t0_share:.2g}% of that image's light within {K} edges and "
                f"win almost no pixel: connecting to the lens (t = 1) samples the same paths far better."
                if t0_share is not None else "")
    return (f"**Figure 5.** Which technique carries the light: per pixel, the technique (s, t) with the largest "
            f"MIS-weighted contribution (BPT, balance heuristic) among paths of up to {K} edges, each technique's "
            f"image box-filtered over 3×3 pixels before the comparison, colour-coded, next to the image ({desc}; "
            f"`glass_caustic` and `cornell_box` are the renders of figures 1 and 2). On `glass_caustic` "
            f"next-event estimation (s = 1, t = 2) carries the directly lit floor and light tracing (s = 4, t = 1: "
            f"light, two refractions, floor, camera) the caustic; on the sphere, s = 1, t = 4 (through the glass to "
            f"the floor behind it, then next-event estimation) above and s = 1, t = 3 (the floor reflected in the "
            f"glass) below, where the refracted view falls into the shadow. In the Cornell box next-event "
            f"estimation carries what the light sees, light tracing (s = 2, t = 1) much of the side walls, and the "
            f"ceiling and the short block's front face, lit only indirectly, go to paths of 3 edges. In `lamp_room`, "
            f"Veach's bidirectional test, the camera-side techniques s ≤ 1 (all that PT has) win only on the glass sphere: "
            f"the ceiling patch lit through the shade goes to light tracing (s = 2, t = 1), and the walls and the "
            f"floor, lit only indirectly, to techniques whose light subpath leaves the shade before the connection "
            f"({lamp_top} of the pixels)." + dof_note)


FIGURES = {1: figure1, 2: figure2, 3: figure3, 4: figure4, 5: figure5}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=HERE, help="output directory (default: docs/)")
    ap.add_argument("--only", nargs="*", type=int, choices=sorted(FIGURES), help="render only these figures")
    ap.add_argument("--quick", action="store_true", help="tiny sizes and samples (a check of the script)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help=f"override a size/sample/time setting ({', '.join(FULL)})")
    args = ap.parse_args(argv)
    P = dict(QUICK if args.quick else FULL)
    for item in args.set:
        k, v = item.split("=", 1)
        if k not in P:
            ap.error(f"--set: unknown setting {k!r}; one of {', '.join(P)}")
        P[k] = type(P[k])(float(v)) if isinstance(P[k], int) else float(v)
    os.makedirs(args.out, exist_ok=True)
    log, store, captions = {}, {}, {}
    t0 = time.perf_counter()
    for n in args.only or sorted(FIGURES):
        print(f"figure {n}")
        captions[n] = FIGURES[n](P, args.out, log, store)
    total = time.perf_counter() - t0
    meta_path = os.path.join(args.out, "figures.json")
    meta = {}
    if os.path.isfile(meta_path) and args.only:
        with open(meta_path) as f:
            meta = json.load(f)
    meta.setdefault("captions", {}).update({str(k): v for k, v in captions.items()})
    meta.setdefault("renders", {}).update(log)
    meta["settings"] = P
    meta["last_run_seconds"] = round(total, 1)
    import platform
    meta["machine"] = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    with open(meta_path, "w") as f:
        json.dump(meta, f, indent=1, default=str)
    files = {1: ["fig1_pt_lt_bpt.png"], 2: ["fig2_pyramid_weighted.png", "fig2_pyramid_unweighted.png"],
             3: ["fig3_mis.png"], 4: ["fig4_convergence.png"], 5: ["fig5_technique_map.png"]}
    with open(os.path.join(args.out, "figures.md"), "w") as f:
        for k in sorted(meta["captions"], key=int):
            for fn in files[int(k)]:
                f.write(f"![figure {k}](docs/{fn})\n")
            f.write("\n" + meta["captions"][k] + "\n\n")
    print(f"done in {total:.0f} s")


if __name__ == "__main__":
    main()
