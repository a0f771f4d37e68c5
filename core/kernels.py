"""Fused loops for the renderer's hottest steps (most of them for Lambertian scenes),
compiled by numba.

numpy evaluates an expression one operation at a time, each a pass over the whole batch,
so a connection (a few dozen operations on gathered rows) spends most of its time
reading and writing memory. A kernel here does the same arithmetic in one pass per path,
gathering its inputs as it goes. Each kernel has a general twin in numpy (the code that
calls it), which runs when the inputs are not the kernel's case; both compute the same
formulas, and tests/test_kernels.py checks that they agree.

Kernels are batch functions (loops over paths inside compiled code, never Python loops
over rays), release the GIL (two worker threads), follow IEEE arithmetic (a division by
zero gives inf or NaN, as in numpy, and the film drops non-finite samples) and are cached
on disk after their first compilation, in the per-user folder core/cachedir.py names."""
from __future__ import annotations

import numpy as np

from . import cachedir

cachedir.configure()            # before numba's first import: it reads NUMBA_CACHE_DIR then
try:
    import numba
except ImportError as e:
    raise ImportError(f"Duality's renderer needs numba, which compiles its kernels (core/kernels.py), "
                      f"and numba does not import: {e}. Install it (pip install numba), or reinstall "
                      f"the add-on package, which bundles it", name="numba") from e
numba.core.config.reload_config()   # a numba imported earlier (by other code) reads the folder too

ENABLED = True      # the kernels always run where their case applies

HEURISTIC_CODE = {"balance": 0, "power": 1, "uniform": 2}


def _jit(fn, **options):
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy", **options)(fn)
    except RuntimeError:       # no writable cache folder: compile in each process instead
        return numba.njit(nogil=True, error_model="numpy", **options)(fn)


# --- shared


def _mis(r, h):
    """paths.mis_power for one ratio: r (balance, h = 0), r² (power, 1), [r > 0] (uniform, 2)."""
    if h == 0:
        return r
    if h == 1:
        return r * r
    return 1.0 if r > 0 else 0.0


mis = _jit(_mis, inline="always")


def _pick(cdf, x):
    """The number of entries of cdf[:-1] that are <= x (sampling.sample_discrete)."""
    lo, hi = 0, len(cdf) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


pick = _jit(_pick, inline="always")


def _emitter_point(cdf, select, p0, e1, e2, area, u0, u1, u2):
    """Emitters.sample_position for emissive triangles: the triangle picked by power (u0),
    a uniform point on it (sampling.uniform_triangle) and the density of both."""
    k = pick(cdf, np.float64(u0))
    su = np.sqrt(u1)
    b1, b2 = u2 * su, np.float32(1.0) - su
    return (k, p0[k, 0] + e1[k, 0] * b1 + e2[k, 0] * b2, p0[k, 1] + e1[k, 1] * b1 + e2[k, 1] * b2,
            p0[k, 2] + e1[k, 2] * b1 + e2[k, 2] * b2, select[k] * (1.0 / area[k]))


emitter_point = _jit(_emitter_point, inline="always")


# --- ray offsets (the one rule; core.geometry's offset_bound, spawn and shadow_segment are
# its numpy twins, and they read these constants: numba freezes a module's globals into its
# cached code, so they live in this file, whose edits recompile it)

# Embree intersects in float32: a coordinate x is known to half an ulp, 2^-24 |x|, and
# Embree's test of a ray leaving a point rounds the point and the triangle's vertices
# alike. The bound on that error along a normal n is OFFSET_REL dot(|n|, |p|), 32 ulps of
# each coordinate (Cycles' ray_offset steps 32 ulps; pbrt-v4's OffsetRayOrigin takes
# dot(|n|, pError)), plus OFFSET_FLOOR for points near the origin. A point on a triangle
# is bounded by its triangle's vertices too (PreparedScene.tri_bound: the same bound at
# their largest coordinates), which a triangle far larger than the point's distance from
# the origin needs: Embree rounds the vertices, not the point.
OFFSET_REL = np.float32(2.0 ** -18)
OFFSET_FLOOR = np.float32(1e-6)


def _offset_bound(px, py, pz, nx, ny, nz):
    """The float32 error bound of point p along unit normal n (geometry.offset_bound)."""
    return (abs(nx) * abs(px) + abs(ny) * abs(py) + abs(nz) * abs(pz)) * OFFSET_REL + OFFSET_FLOOR


offset_bound = _jit(_offset_bound, inline="always")


def _spawn_step(px, py, pz, nx, ny, nz, c, floor):
    """The signed distance along n a ray leaving p moves its origin: the bound (at least
    `floor`, its triangle's), on the side of n where the ray's direction has cosine c >= 0
    with it (geometry.spawn)."""
    e = max(offset_bound(px, py, pz, nx, ny, nz), floor)
    return e if c >= 0 else -e


spawn_step = _jit(_spawn_step, inline="always")


# --- the walk: primary rays, hits to vertices, Lambert sampling, the next rays


def _pinhole_rays(pixel, u, crop_w, crop_x, crop_y, left, top, pw, ph, right, up, fwd, d, cos):
    """sensors.pinhole.sample_rays: the unit direction through crop pixel `pixel` jittered
    by u (film plane at distance 1: left and top edges, pixel size pw, ph; the camera's
    right, up and forward axes, float64) and its cosine to the view axis."""
    for i in range(len(pixel)):
        py, px = pixel[i] // crop_w, pixel[i] % crop_w
        x = left + ((px + np.float64(u[i, 0])) + crop_x) * pw
        y = top - ((py + np.float64(u[i, 1])) + crop_y) * ph
        dx = np.float32(x * right[0] + y * up[0] + fwd[0])
        dy = np.float32(x * right[1] + y * up[1] + fwd[1])
        dz = np.float32(x * right[2] + y * up[2] + fwd[2])
        inv = np.float32(1.0) / np.sqrt(dx * dx + dy * dy + dz * dz)
        d[i, 0], d[i, 1], d[i, 2] = dx * inv, dy * inv, dz * inv
        cos[i] = inv


pinhole_rays = _jit(_pinhole_rays)


def _surface_hits(tri, u, v, prev_p, pdf_dir, beta, idx, p0, e1, e2, ng_tab, tri_mat, mat_color, depth,
                  d2prev, pdf_fwd, mat_row, tri_row, length,
                  out_idx, out_tri, out_mat, p, ng, wprev, cg, color, beta_h, bc):
    """The walk's step from Embree's hits to stored vertices, for flat-shaded scenes
    without textures (paths.random_walk does the same in numpy otherwise): for every ray
    i that hit triangle tri[i], the hit point (from the barycentrics u, v, as
    PreparedScene.surface: its error depends on the triangle, not on the ray's origin),
    its normal, material and colour, the unit direction back to the previous vertex and
    their squared distance, the cosine there and the forward area density; slot `depth`
    of the per-path arrays (d2prev, pdf_fwd, mat_row, tri_row: rows of the subpath's
    (V, N) arrays; length) is written for paths idx[i]; the results (path, triangle,
    material and the (N, 3) rows) are compacted to the front. Returns the hit count."""
    m = 0
    for i in range(len(tri)):
        t = tri[i]
        if t < 0:
            continue
        k = idx[i]
        px = p0[t, 0] + e1[t, 0] * u[i] + e2[t, 0] * v[i]
        py = p0[t, 1] + e1[t, 1] * u[i] + e2[t, 1] * v[i]
        pz = p0[t, 2] + e1[t, 2] * u[i] + e2[t, 2] * v[i]
        sx, sy, sz = prev_p[i, 0] - px, prev_p[i, 1] - py, prev_p[i, 2] - pz
        d2 = max(np.float64(sx * sx + sy * sy + sz * sz), 1e-30)
        inv = np.float32(1.0) / np.sqrt(np.float32(d2))
        wx, wy, wz = sx * inv, sy * inv, sz * inv
        c = wx * ng_tab[t, 0] + wy * ng_tab[t, 1] + wz * ng_tab[t, 2]
        mt = tri_mat[t]
        d2prev[k] = d2
        pdf_fwd[k] = pdf_dir[i] * np.float64(abs(c)) / d2
        mat_row[k] = mt
        tri_row[k] = t
        length[k] = depth + 1
        out_idx[m], out_tri[m], out_mat[m] = k, t, mt
        p[m, 0], p[m, 1], p[m, 2] = px, py, pz
        wprev[m, 0], wprev[m, 1], wprev[m, 2] = wx, wy, wz
        cg[m] = c
        for j in range(3):
            ng[m, j] = ng_tab[t, j]
            color[m, j] = mat_color[mt, j]
            beta_h[m, j] = beta[i, j]
            bc[m, j] = beta[i, j] * mat_color[mt, j]
        m += 1
    return m


surface_hits = _jit(_surface_hits)


def _lambert_sample(cg, cs, ns, ng, color, u, cos_phi, sin_phi, ws, weight, pdf):
    """bsdfs.diffuse.sample in one pass: a cosine-distributed direction about the shading
    normal on the side of the given direction (its cosines with ng and ns: cg, cs), the
    weight f cos / pdf (the colour, or 0 for a sample below the geometry) and the density.
    cos_phi, sin_phi: of 2 pi u[:, 1], from numpy (its SIMD sin and cos are faster than
    the scalar ones a loop with branches gets)."""
    one = np.float32(1.0)
    for i in range(len(cg)):
        side = one if cg[i] >= 0 else -one
        nx, ny, nz = ns[i, 0] * side, ns[i, 1] * side, ns[i, 2] * side
        u1 = u[i, 0]
        r = np.sqrt(u1)
        lx, ly = r * cos_phi[i], r * sin_phi[i]
        cos_s = np.sqrt(max(np.float32(0.0), one - u1))
        sign = one if nz >= 0 else -one
        a = -one / (sign + nz)
        bxy = nx * ny * a
        snx = sign * nx
        wx = lx * (one + snx * nx * a) + ly * bxy + cos_s * nx
        wy = lx * (sign * bxy) + ly * (sign + ny * ny * a) + cos_s * ny
        wz = cos_s * nz - lx * snx - ly * ny
        ws[i, 0], ws[i, 1], ws[i, 2] = wx, wy, wz
        ok = (wx * ng[i, 0] + wy * ng[i, 1] + wz * ng[i, 2]) * side > 0 and cs[i] * side > 0 and cos_s > 0
        for c in range(3):
            weight[i, c] = color[i, c] if ok else np.float32(0.0)
        pdf[i] = np.float64(cos_s) * (1 / np.pi)


lambert_sample = _jit(_lambert_sample)


def _survivors(weight, pdf, u, rr, alive):
    """Paths that go on after sampling a direction: a non-zero weight and density and, with
    Russian roulette (rr), u below the survival probability min(max weight, 1). Fills
    alive and returns the count."""
    m = 0
    for i in range(len(pdf)):
        w = max(weight[i, 0], weight[i, 1], weight[i, 2])
        ok = w > 0 and pdf[i] > 0
        if rr:
            ok = ok and u[i] < min(w, np.float32(1.0))
        alive[i] = ok
        m += ok
    return m


survivors = _jit(_survivors)


def _extend(alive, idx, ws, weight, pdf, beta, p, ng, tri, tri_bound, rr, out_idx, out_pdf, out_beta, out_d, out_p,
            out_o):
    """The walk's next rays for the paths `alive` keeps: throughput beta x weight (over the
    survival probability with Russian roulette), the sampled direction, the origin nudged
    off the surface to the side the direction leaves towards (spawn_step; tri: the
    triangles of p, tri_bound: their bounds), and the vertex it leaves."""
    m = 0
    for i in range(len(alive)):
        if not alive[i]:
            continue
        out_idx[m], out_pdf[m] = idx[i], pdf[i]
        inv_q = np.float32(1.0)
        if rr:
            inv_q = np.float32(1.0) / min(max(weight[i, 0], weight[i, 1], weight[i, 2]), np.float32(1.0))
        c = ws[i, 0] * ng[i, 0] + ws[i, 1] * ng[i, 1] + ws[i, 2] * ng[i, 2]
        e = spawn_step(p[i, 0], p[i, 1], p[i, 2], ng[i, 0], ng[i, 1], ng[i, 2], c, tri_bound[tri[i]])
        for j in range(3):
            b = beta[i, j] * weight[i, j]
            out_beta[m, j] = b * inv_q if rr else b
            out_d[m, j] = ws[i, j]
            out_p[m, j] = p[i, j]
            out_o[m, j] = p[i, j] + ng[i, j] * e
        m += 1


extend = _jit(_extend)


def _triangle_points(cdf, select, p0, e1, e2, ng, L, two_sided, area, tri_ids, seen, u,
                     p, n, le, two, pdf, tri, visible):
    """Emitters.sample_position for scenes whose emitters are all triangles: pick one by
    power (u[:, 0], as sampling.sample_discrete), a uniform point on it (u[:, 1:3], as
    sampling.uniform_triangle) and the record's fields (seen: per scene triangle, camera
    rays see it; empty: all do)."""
    for i in range(u.shape[0]):
        k, p[i, 0], p[i, 1], p[i, 2], pdf[i] = emitter_point(cdf, select, p0, e1, e2, area, u[i, 0], u[i, 1], u[i, 2])
        for c in range(3):
            n[i, c] = ng[k, c]
            le[i, c] = L[k, c]
        two[i] = two_sided[k]
        tri[i] = tri_ids[k]
        visible[i] = seen[tri_ids[k]] if len(seen) else True


triangle_points = _jit(_triangle_points)


# --- MIS bookkeeping of finished subpaths (paths.finish)


def _lambert_reverse(w, wpos, ng_prev, cs_prev, ppos, idx, d2prev, g_rev_prev, g_rev, pdf_rev):
    """One slot j >= 2 of paths.finish in a Lambertian scene: for paths idx, g_rev at j
    (|cos| at vertex j-1 towards j over their squared distance) and the reverse area
    density of vertex j-2 through the Lambert lobe at j-1 (w: wprev rows of vertex j at
    wpos; ng_prev, cs_prev: rows of vertex j-1 at ppos)."""
    for i in range(len(idx)):
        a, b, k = wpos[i], ppos[i], idx[i]
        c = w[a, 0] * ng_prev[b, 0] + w[a, 1] * ng_prev[b, 1] + w[a, 2] * ng_prev[b, 2]
        g_rev[k] = np.float64(abs(c)) / d2prev[k]
        side = np.float32(1.0) if -c >= 0 else np.float32(-1.0)
        pdf_rev[k] = np.float64(max(cs_prev[b] * side, np.float32(0.0))) * (1 / np.pi) * g_rev_prev[k]


lambert_reverse = _jit(_lambert_reverse)


def _mis_sums(fwd, rev, v, S, J, h):
    """paths.finish's running MIS sums S[j] = m(pdf_rev[j] / pdf_fwd[j]) (v[j] + S[j-1])
    for slots j < J (the ratio 0 where pdf_fwd is 0)."""
    N = fwd.shape[1]
    for j in range(J):
        for k in range(N):
            f = fwd[j, k]
            pos = f > 0
            r = rev[j, k] * (1.0 if pos else 0.0) / (f + (0.0 if pos else 1.0))
            prev = S[j - 1, k] if j > 0 else 0.0
            S[j, k] = mis(r, h) * ((1.0 if v[j, k] else 0.0) + prev)


mis_sums = _jit(_mis_sums)


# --- connections (techniques.connect and join)


def _joinable(length, mat_row, light_row, mat_delta, j, mask, idx):
    """Paths whose vertex j exists, is a surface point (light_row -1) and has a non-delta
    part (mat_delta false): the mask and, compacted, the indices; returns their count."""
    n = 0
    for k in range(len(length)):
        ok = length[k] > j and light_row[k] == -1 and not mat_delta[mat_row[k]]
        mask[k] = ok
        if ok:
            idx[n] = k
            n += 1
    return n


joinable = _jit(_joinable)


def _pair_rows(first, other_mask, zinv, yinv, idx, zpos, ypos):
    """Paths whose camera and light vertices can both be joined: those of `first` (the
    sorted joinable paths of one side) that other_mask admits, with the row of each vertex
    among its slot's rows (zinv, yinv: path -> row); returns the count, or -1 when a vertex
    has no row there (the caller's general code then runs)."""
    m = 0
    for i in range(len(first)):
        k = first[i]
        if other_mask[k]:
            if zinv[k] < 0 or yinv[k] < 0:
                return -1
            idx[m], zpos[m], ypos[m] = k, zinv[k], yinv[k]
            m += 1
    return m


pair_rows = _jit(_pair_rows)


def _edge(ax, ay, az, bx, by, bz):
    """The unit direction from a to b and their squared distance (float32, as join's
    _unit, returned as float64)."""
    wx, wy, wz = bx - ax, by - ay, bz - az
    d2 = wx * wx + wy * wy + wz * wz
    inv = np.float32(1.0) / np.sqrt(max(d2, np.float32(1e-30)))
    return wx * inv, wy * inv, wz * inv, np.float64(d2)


edge = _jit(_edge, inline="always")


def _lambert_end(wx, wy, wz, ng, ns, cg, cs, a):
    """The two-sided Lambert BSDF at row a of a vertex for a new direction w, on the side
    the walk arrived from (its cosines cg, cs with ng, ns; join's _lambert and _cos_pdf):
    w . ng, the densities of w and of the arriving direction, |cos| / pi of w, and
    whether f is non-zero."""
    c_g = wx * ng[a, 0] + wy * ng[a, 1] + wz * ng[a, 2]
    c_s = wx * ns[a, 0] + wy * ns[a, 1] + wz * ns[a, 2]
    side = np.float32(1.0) if cg[a] >= 0 else np.float32(-1.0)
    cos_w, cos_in = c_s * side, cs[a] * side
    ok = c_g * side > 0 and cos_in > 0 and cos_w > 0
    return (c_g, np.float64(cos_w) * (1 / np.pi), np.float64(cos_in) * (1 / np.pi),
            abs(cos_w) * np.float32(1.0 / np.pi), ok)


lambert_end = _jit(_lambert_end, inline="always")


def _rivals(m_near, m_far, delta_prev, v_prev, s_prev, has_s):
    """One side's MIS sum (join's _camera_sum, _light_sum): the technique one vertex
    shorter on that side (m_near, if the edge before is not delta) and, through it, the
    rest (m_far times v and the subpath's running S)."""
    inner = (1.0 if v_prev else 0.0) + (s_prev if has_s else 0.0)
    return m_near * ((0.0 if delta_prev else 1.0) + m_far * inner)


rivals = _jit(_rivals, inline="always")


def _keep(m, i, vr, vg, vb, w, out_i, out_value, out_weight):
    """Row m of a connection kernel's outputs: path i (of idx), its value and MIS weight."""
    out_i[m] = i
    out_value[m, 0], out_value[m, 1], out_value[m, 2] = vr, vg, vb
    out_weight[m] = w


keep = _jit(_keep, inline="always")


def _shadow_ray(ox, oy, oz, tx, ty, tz, m, ray_o, ray_d, ray_t):
    """Row m of a shadow-ray batch from o to the target t, both already off their surfaces
    (geometry.shadow_segment: seg / max(|seg|, 1e-30), and tmax short of t by the float32
    bound of a point as far out as |o| + |seg|: Embree's distances along the ray are only
    that exact)."""
    sx, sy, sz = tx - ox, ty - oy, tz - oz
    dist = np.sqrt(sx * sx + sy * sy + sz * sz)
    r = np.float32(1.0) / max(dist, np.float32(1e-30))
    ray_o[m, 0], ray_o[m, 1], ray_o[m, 2] = ox, oy, oz
    ray_d[m, 0], ray_d[m, 1], ray_d[m, 2] = sx * r, sy * r, sz * r
    ray_t[m] = dist - ((max(abs(ox), abs(oy), abs(oz)) + dist) * OFFSET_REL + OFFSET_FLOOR)


shadow_ray = _jit(_shadow_ray, inline="always")


def _shadow_between(ax, ay, az, anx, any_, anz, ca, fa, bx, by, bz, bnx, bny, bnz, cb, fb, m, ray_o, ray_d, ray_t):
    """Row m of a shadow-ray batch between surface points a and b, each moved off its
    surface by its own bound (spawn_step; fa, fb: their triangles' bounds) to the side the
    segment leaves it from (ca, cb: the cosines of the segment's direction away from a, b
    with their normals)."""
    ea = spawn_step(ax, ay, az, anx, any_, anz, ca, fa)
    eb = spawn_step(bx, by, bz, bnx, bny, bnz, cb, fb)
    shadow_ray(ax + anx * ea, ay + any_ * ea, az + anz * ea, bx + bnx * eb, by + bny * eb, bz + bnz * eb,
               m, ray_o, ray_d, ray_t)


shadow_between = _jit(_shadow_between, inline="always")


def _lambert_nee(zp, zng, zns, zbc, zcg, zcs, zpos, u, cdf, select, p0, e1, e2, tng, tL, ttwo, tarea,
                 idx, pixel_of, h, bpt, z_tri, t_ids, tri_bound,
                 cz_fwd, cz_fwd_prev, cz_grev, cz_delta_prev, cz_v_prev, cz_s_prev, cz_has_s,
                 out_i, out_value, out_weight, ray_o, ray_d, ray_t):
    """Technique (1, t), t >= 2, in scenes lit by emissive triangles alone: camera vertex t-1
    (Lambertian) of paths idx joined to a point y on an emitter chosen by power and
    uniform on it (u, as Emitters.sample_direct draws it), as techniques.join computes it;
    `bpt`: the camera-side rivals count too (else path tracing's s = 0 alone competes);
    t_ids: the emitters' scene triangles. Outputs as lambert_join."""
    m = 0
    for i in range(len(idx)):
        a, k = zpos[i], idx[i]
        if pixel_of[k] < 0:
            continue
        # the emitter point (Emitters.sample_position)
        e, yx, yy, yz, pick_pdf = emitter_point(cdf, select, p0, e1, e2, tarea, u[i, 0], u[i, 1], u[i, 2])
        wx, wy, wz, d2 = edge(zp[a, 0], zp[a, 1], zp[a, 2], yx, yy, yz)
        cg_z, pdf_z_to_y, pdf_z_to_c, fac_z, ok = lambert_end(wx, wy, wz, zng, zns, zcg, zcs, a)
        if not ok:
            continue
        # the emitter: Le |cos| at y towards z, over the density that picked y
        c_y = -(wx * tng[e, 0] + wy * tng[e, 1] + wz * tng[e, 2])
        if not (pick_pdf > 0 and (ttwo[e] or c_y > 0)):
            continue
        le = abs(c_y)
        f = np.float32(np.float64(fac_z) * (1.0 / pick_pdf) / d2)
        vr = zbc[a, 0] * (tL[e, 0] * le) * f
        vg = zbc[a, 1] * (tL[e, 1] * le) * f
        vb = zbc[a, 2] * (tL[e, 2] * le) * f
        if not max(vr, vg, vb) > 0:
            continue
        c64 = np.float64(c_y)
        pdf_y_to_z = (0.5 * abs(c64) if ttwo[e] else max(c64, 0.0)) / np.pi
        # next-event and light-path densities of y agree for triangles (the ratio is 1)
        m_z = mis(pdf_y_to_z * abs(np.float64(cg_z)) / d2 / cz_fwd[k] * 1.0, h)
        m_y = mis(pdf_z_to_y * abs(c64) / d2 / pick_pdf, h)
        sc = 0.0
        if bpt:
            m_zp = mis(pdf_z_to_c * cz_grev[k] / cz_fwd_prev[k], h)
            sc = rivals(m_z, m_zp, cz_delta_prev[k], cz_v_prev[k], cz_s_prev[k], cz_has_s)
        keep(m, i, vr, vg, vb, 1.0 / (1.0 + sc + m_y), out_i, out_value, out_weight)
        shadow_between(zp[a, 0], zp[a, 1], zp[a, 2], zng[a, 0], zng[a, 1], zng[a, 2], cg_z, tri_bound[z_tri[k]],
                       yx, yy, yz, tng[e, 0], tng[e, 1], tng[e, 2], c_y, tri_bound[t_ids[e]], m, ray_o, ray_d, ray_t)
        m += 1
    return m


lambert_nee = _jit(_lambert_nee)


def _lambert_join(zp, zng, zns, zbc, zcg, zcs, zpos, yp, yng, yns, ybc, ycg, ycs, ypos,
                  idx, pixel_of, h, z_tri, y_tri, tri_bound,
                  cz_fwd, cz_fwd_prev, cz_grev, cz_delta_prev, cz_v_prev, cz_s_prev, cz_has_s,
                  ly_fwd, ly_fwd_prev, ly_grev, ly_delta_prev, ly_v_prev, ly_s_prev, ly_has_s,
                  out_i, out_value, out_weight, ray_o, ray_d, ray_t):
    """Technique (s, t), s >= 2 and t >= 2, between Lambertian vertices z (camera vertex
    t-1) and y (light vertex s-1) of paths idx, as techniques.join computes it: the value
    f / p, the MIS weight (balance, power or uniform: h = 0, 1, 2) and the shadow ray from
    z to y, both ends nudged off their surfaces (by spawn_step: z_tri, y_tri are the
    vertices' triangles, tri_bound PreparedScene.tri_bound). Rows of z live at zpos in
    the z arrays, of y at ypos; per-vertex scalars are the (N,) slots of the subpaths'
    arrays. Writes
    the paths whose value is non-zero and whose pixel exists to the front of the outputs
    and returns their count."""
    inv_pi = np.float32(1.0 / np.pi)
    m = 0
    for i in range(len(idx)):
        a, b, k = zpos[i], ypos[i], idx[i]
        if pixel_of[k] < 0:
            continue
        wx, wy, wz, d2 = edge(zp[a, 0], zp[a, 1], zp[a, 2], yp[b, 0], yp[b, 1], yp[b, 2])
        # camera end: Lambert at z with the arriving cosines the walk kept
        cg_z, pdf_z_to_y, pdf_z_to_c, fac_z, ok = lambert_end(wx, wy, wz, zng, zns, zcg, zcs, a)
        if not ok:
            continue
        # light end: Lambert at y towards z (importance mode) with Veach's adjoint factor
        cy, pdf_y_to_z, pdf_y_to_l, _, ok = lambert_end(-wx, -wy, -wz, yng, yns, ycg, ycs, b)
        den = abs(ycg[b])
        if not (ok and den > 0):
            continue
        fac_y = abs(ycs[b]) * abs(cy) / den * inv_pi
        f = np.float32(np.float64(fac_z * fac_y) / d2)
        vr = zbc[a, 0] * ybc[b, 0] * f
        vg = zbc[a, 1] * ybc[b, 1] * f
        vb = zbc[a, 2] * ybc[b, 2] * f
        if not max(vr, vg, vb) > 0:
            continue
        # MIS: the densities with which the other side would generate each endpoint
        m_z = mis(pdf_y_to_z * abs(np.float64(cg_z)) / d2 / cz_fwd[k], h)
        m_y = mis(pdf_z_to_y * abs(np.float64(cy)) / d2 / ly_fwd[k], h)
        m_zp = mis(pdf_z_to_c * cz_grev[k] / cz_fwd_prev[k], h)
        m_yp = mis(pdf_y_to_l * ly_grev[k] / ly_fwd_prev[k], h)
        sc = rivals(m_z, m_zp, cz_delta_prev[k], cz_v_prev[k], cz_s_prev[k], cz_has_s)
        sl = rivals(m_y, m_yp, ly_delta_prev[k], ly_v_prev[k], ly_s_prev[k], ly_has_s)
        keep(m, i, vr, vg, vb, 1.0 / (1.0 + sc + sl), out_i, out_value, out_weight)
        # shadow ray from z to y, each end nudged to the side the edge leaves from
        shadow_between(zp[a, 0], zp[a, 1], zp[a, 2], zng[a, 0], zng[a, 1], zng[a, 2], cg_z, tri_bound[z_tri[k]],
                       yp[b, 0], yp[b, 1], yp[b, 2], yng[b, 0], yng[b, 1], yng[b, 2], cy, tri_bound[y_tri[k]],
                       m, ray_o, ray_d, ray_t)
        m += 1
    return m


lambert_join = _jit(_lambert_join)


def _pinhole_land(yx, yy, yz, cam, crop, area):
    """Pinhole.connect for one point y: the unit direction from the pinhole to y
    (normalised in float64, as connect does), their squared distance, the cosine with the
    view axis, the film pixel (px, py) the direction lands in and W_e there; `ok` is false
    behind the camera and off the crop window. cam: as lambert_splat's."""
    left, top, pw, ph = cam[4, 0], cam[4, 1], cam[4, 2], cam[4, 3]
    wx, wy, wz = yx - cam[0, 0], yy - cam[0, 1], yz - cam[0, 2]
    d2 = np.float64(wx * wx + wy * wy + wz * wz)
    inv = np.float32(1.0 / np.sqrt(max(d2, 1e-30)))
    wx, wy, wz = wx * inv, wy * inv, wz * inv
    cos = wx * cam[1, 0] + wy * cam[1, 1] + wz * cam[1, 2]
    if not cos > np.float32(1e-8):
        return False, wx, wy, wz, d2, cos, np.int64(0), np.int64(0), 0.0
    x = (wx * cam[2, 0] + wy * cam[2, 1] + wz * cam[2, 2]) / cos
    y = (wx * cam[3, 0] + wy * cam[3, 1] + wz * cam[3, 2]) / cos
    px = np.int64(np.floor((x - left) / pw))
    py = np.int64(np.floor((top - y) / ph))
    ok = px >= crop[0] and px < crop[2] and py >= crop[1] and py < crop[3]
    c2 = np.float64(cos) * np.float64(cos)
    return ok, wx, wy, wz, d2, cos, px, py, 1.0 / (area * c2 * c2)


pinhole_land = _jit(_pinhole_land, inline="always")


def _splat_row(m, i, vr, vg, vb, w, px, py, crop, crop_w, cam, yx, yy, yz, nx, ny, nz, c, floor,
               out_i, out_px, out_value, out_weight, ray_o, ray_d, ray_t):
    """Row m of a splat kernel's outputs: keep's row, the crop pixel (px, py) and the
    shadow ray from the pinhole to y, nudged off y's surface (normal n; floor: its
    triangle's bound) to the side that faces the camera (c: the cosine there)."""
    keep(m, i, vr, vg, vb, w, out_i, out_value, out_weight)
    out_px[m] = (py - crop[1]) * crop_w + (px - crop[0])
    e = spawn_step(yx, yy, yz, nx, ny, nz, c, floor)
    shadow_ray(cam[0, 0], cam[0, 1], cam[0, 2], yx + nx * e, yy + ny * e, yz + nz * e, m, ray_o, ray_d, ray_t)


splat_row = _jit(_splat_row, inline="always")


def _lambert_splat(yp, yng, yns, ybc, ycg, ycs, ypos, idx, cam, crop, crop_w, area, h, weighted, y_tri, tri_bound,
                   ly_fwd, ly_fwd_prev, ly_grev, ly_delta_prev, ly_v_prev, ly_s_prev, ly_has_s,
                   out_i, out_px, out_value, out_weight, ray_o, ray_d, ray_t):
    """Technique (s, 1), s >= 2: Lambertian light vertex s-1 of paths idx joined to a
    pinhole camera, as techniques.join and sensors.pinhole compute it: W_e and the crop
    pixel the direction lands in, the value, the MIS weight (`weighted`; light tracing's
    own weight is 1, as no other technique competes) and the shadow ray from the pinhole.
    cam: position, forward, right and up (rows 0-3) and, in row 4, the film's left and top
    edges and a pixel's width and height on the plane at distance 1 (float32). Outputs as
    lambert_join, and the pixel of each in out_px."""
    inv_pi = np.float32(1.0 / np.pi)
    m = 0
    for i in range(len(idx)):
        b, k = ypos[i], idx[i]
        ok, wx, wy, wz, d2, cos, px, py, we = pinhole_land(yp[b, 0], yp[b, 1], yp[b, 2], cam, crop, area)
        if not ok:
            continue
        fac_z = we * np.float64(cos)
        # light end: Lambert at y towards the camera (importance mode), Veach's adjoint factor
        cy, _, pdf_y_to_l, _, ok = lambert_end(-wx, -wy, -wz, yng, yns, ycg, ycs, b)
        den = abs(ycg[b])
        if not (ok and den > 0):
            continue
        fac_y = abs(ycs[b]) * abs(cy) / den * inv_pi
        f = np.float32(fac_z * fac_y / d2)
        vr, vg, vb = ybc[b, 0] * f, ybc[b, 1] * f, ybc[b, 2] * f
        if not max(vr, vg, vb) > 0:
            continue
        w = 1.0
        if weighted:
            # the pinhole cannot be hit: no camera-side rival (SC = 0)
            m_y = mis(fac_z * abs(np.float64(cy)) / d2 / ly_fwd[k], h)
            m_yp = mis(pdf_y_to_l * ly_grev[k] / ly_fwd_prev[k], h)
            w = 1.0 / (1.0 + rivals(m_y, m_yp, ly_delta_prev[k], ly_v_prev[k], ly_s_prev[k], ly_has_s))
        splat_row(m, i, vr, vg, vb, w, px, py, crop, crop_w, cam, yp[b, 0], yp[b, 1], yp[b, 2],
                  yng[b, 0], yng[b, 1], yng[b, 2], cy, tri_bound[y_tri[k]], out_i, out_px, out_value, out_weight, ray_o, ray_d, ray_t)
        m += 1
    return m


lambert_splat = _jit(_lambert_splat)


def _emitter_splat(p, n, L, two_sided, pdf_origin, seen, cam, crop, crop_w, area, h, weighted, tri, tri_bound,
                   out_i, out_px, out_value, out_weight, ray_o, ray_d, ray_t):
    """Technique (1, 1) with emissive triangles alone: light vertex 0 of every path (its
    record p, n, L, two_sided, pdf_origin; seen: camera rays see it, empty: all do) joined
    to a pinhole camera, as techniques.join computes it: Le |cos| W_e cos / (pdf d²), the
    MIS weight against the camera ray that hits the emitter (s = 0, t = 2; the pinhole
    itself cannot be hit) and the shadow ray from the pinhole. Outputs as lambert_splat."""
    m = 0
    for i in range(len(pdf_origin)):
        if len(seen) and not seen[i]:
            continue
        ok, wx, wy, wz, d2, cos, px, py, we = pinhole_land(p[i, 0], p[i, 1], p[i, 2], cam, crop, area)
        pick = pdf_origin[i]
        if not (ok and pick > 0):
            continue
        fac_z = we * np.float64(cos)
        # the emitter towards the camera: Le |cos| where it emits on that side
        c_y = -(wx * n[i, 0] + wy * n[i, 1] + wz * n[i, 2])
        if not (two_sided[i] or c_y > 0):
            continue
        le = abs(c_y)
        f = np.float32(fac_z * (1.0 / pick) / d2)
        vr, vg, vb = (L[i, 0] * le) * f, (L[i, 1] * le) * f, (L[i, 2] * le) * f
        if not max(vr, vg, vb) > 0:
            continue
        w = 1.0
        if weighted:
            w = 1.0 / (1.0 + mis(fac_z * abs(np.float64(c_y)) / d2 / pick, h))
        splat_row(m, i, vr, vg, vb, w, px, py, crop, crop_w, cam, p[i, 0], p[i, 1], p[i, 2],
                  n[i, 0], n[i, 1], n[i, 2], c_y, tri_bound[tri[i]], out_i, out_px, out_value, out_weight, ray_o, ray_d, ray_t)
        m += 1
    return m


emitter_splat = _jit(_emitter_splat)


def _clear_rows(clear, out_i, value, weight, idx, pixel_of, px, sample, pixel, val, wt):
    """The rows of a connection kernel's outputs whose shadow ray is clear (Embree's
    occlusion answer `clear` non-zero) and whose value and weight are finite (the film
    never sees others: integrators.collect), compacted: the camera sample idx[out_i], its
    pixel (px: the kernel's own, if any; else pixel_of[sample]), the value and the weight
    as float32. Returns the count kept and the count dropped as non-finite."""
    n = 0
    dropped = 0
    own = len(px) > 0
    for r in range(len(clear)):
        if clear[r] == 0:
            continue
        vr, vg, vb, w = value[r, 0], value[r, 1], value[r, 2], weight[r]
        if not (np.isfinite(vr) and np.isfinite(vg) and np.isfinite(vb) and np.isfinite(w)):
            dropped += 1
            continue
        k = idx[out_i[r]]
        sample[n] = k
        pixel[n] = px[r] if own else pixel_of[k]
        val[n, 0], val[n, 1], val[n, 2] = vr, vg, vb
        wt[n] = np.float32(w)
        n += 1
    return n, dropped


clear_rows = _jit(_clear_rows)


# --- the film


def _rgb_accumulate(pixel, value, weight, out):
    """out[pixel[i]] += value[i] * weight[i] in sample order, as film._pixel_sums's
    bincount adds them (float32 products, float64 sums)."""
    for i in range(len(pixel)):
        q = pixel[i]
        for c in range(3):
            out[q, c] += np.float64(value[i, c] * weight[i])


rgb_accumulate = _jit(_rgb_accumulate)


def _nonzero_rows(out):
    """Indices of the rows of out with a non-zero entry."""
    keep = np.empty(out.shape[0], np.int64)
    m = 0
    for q in range(out.shape[0]):
        if out[q, 0] != 0 or out[q, 1] != 0 or out[q, 2] != 0:
            keep[m] = q
            m += 1
    return keep[:m]


nonzero_rows = _jit(_nonzero_rows)


# --- ray queries


def _hit_triangles(prim, geom, first, tri):
    """Embree's closest hits as scene triangles: prim plus the first triangle of the
    geometry hit (accel.CHUNK triangles a geometry), else -1 (embreex leaves a stale primID
    on misses)."""
    for i in range(len(prim)):
        tri[i] = prim[i] + first[geom[i]] if geom[i] >= 0 else -1


hit_triangles = _jit(_hit_triangles)


def _facing_rays(o, d, tri, dist, normals, offsets, sel, oo, ds, far):
    """paths._may_face_light_shape and the gathers after it: the rays moving against one
    of the planes' normals from in front of it (offsets include the tolerance), compacted
    with their origin, direction and the distance to their hit (inf on a miss: tri -1);
    returns the count."""
    m = 0
    for i in range(o.shape[0]):
        for q in range(normals.shape[0]):
            nx, ny, nz = normals[q, 0], normals[q, 1], normals[q, 2]
            if d[i, 0] * nx + d[i, 1] * ny + d[i, 2] * nz < 0 and o[i, 0] * nx + o[i, 1] * ny + o[i, 2] * nz > offsets[q]:
                sel[m] = i
                for j in range(3):
                    oo[m, j] = o[i, j]
                    ds[m, j] = d[i, j]
                far[m] = dist[i] if tri[i] >= 0 else np.float32(np.inf)
                m += 1
                break
    return m


facing_rays = _jit(_facing_rays)


def _emission_directions(n, two_sided, u, cos_phi, sin_phi, d, pdf):
    """emitters.triangles.sample_direction and pdf_dir for emissive triangles: a cosine-
    distributed direction about the normal (two-sided: a side picked with u[:, 3] < 1/2,
    which is then rescaled), as to_world(cosine_hemisphere(...)) computes it, and its
    solid-angle density. cos_phi, sin_phi: of 2 pi u[:, 4], from numpy."""
    top = np.float32(0.99999994)
    one = np.float32(1.0)
    for i in range(len(pdf)):
        u1 = u[i, 3]
        nx, ny, nz = n[i, 0], n[i, 1], n[i, 2]
        if two_sided[i]:
            flip = u1 < 0.5
            u1 = np.float32(2) * u1 if flip else np.float32(2) * u1 - one
            u1 = min(max(u1, np.float32(0.0)), top)
            if flip:
                nx, ny, nz = -nx, -ny, -nz
        else:
            u1 = min(u1, top)
        r = np.sqrt(u1)
        lx, ly, lz = r * cos_phi[i], r * sin_phi[i], np.sqrt(max(np.float32(0.0), one - u1))
        sign = one if nz >= 0 else -one
        a = -one / (sign + nz)
        bxy = nx * ny * a
        wx = lx * (one + sign * nx * nx * a) + ly * bxy + lz * nx
        wy = lx * (sign * bxy) + ly * (sign + ny * ny * a) + lz * ny
        wz = lx * (-sign * nx) + ly * (-ny) + lz * nz
        d[i, 0], d[i, 1], d[i, 2] = wx, wy, wz
        c = np.float64(n[i, 0] * wx + n[i, 1] * wy + n[i, 2] * wz)
        pdf[i] = (0.5 * abs(c) if two_sided[i] else max(c, 0.0)) / np.pi


emission_directions = _jit(_emission_directions)
