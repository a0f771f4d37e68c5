"""Mix of two materials by a factor (Blender's Mix Shader): f = (1-k) f_a + k f_b.

A component is picked with probability 1-k / k (the mixing weight, so a delta sample's
weight is the component's own); a non-delta sample gets the mixture density
(1-k) pdf_a + k pdf_b and f |cos| / pdf over the non-delta parts of both; a delta sample
gets the mixture pseudo-density (1-k) pdf_a(delta) + k pdf_b(delta). Components may be
any kind, MIX included (nested Mix Shaders); they take their own table parameters, with
their colours multiplied by the Mix row's colour (1, or the Mix material's texture x vertex
colour at the hit: it tints both components; the components' own textures and vertex
colours are not resolved per hit)."""
import numpy as np

from ..geometry import dot, stack3


def _component(m, which):
    c = m.table.take(which)
    c.color = (c.color * m.color).astype(np.float32)
    return c


def _parts(m):
    return _component(m, m.mix_a), _component(m, m.mix_b), m.mix_factor.astype(np.float64)


def sample(wg, ns, ng, m, u, mode):
    from . import evaluate as ev, pdf as pd, sample as smp
    pa, pb, k = _parts(m)
    n = len(wg)
    ub = u[:, 2].astype(np.float64)
    pick_b = ub < k
    u_re = np.where(pick_b, ub / np.where(k > 0, k, 1), (ub - k) / np.where(k < 1, 1 - k, 1))
    u2 = stack3(u[:, 0], u[:, 1], np.clip(u_re, 0, 1 - 1e-7).astype(np.float32))
    pc = _component(m, np.where(pick_b, m.mix_b, m.mix_a))
    ws, w_c, p_c, delta = smp(pc, wg, ns, ng, u2, mode)
    f = (1 - k)[:, None] * ev(pa, wg, ws, ns, ng, mode) + k[:, None] * ev(pb, wg, ws, ns, ng, mode)
    p_s = (1 - k) * pd(pa, wg, ws, ns, ng, np.zeros(n, bool)) + k * pd(pb, wg, ws, ns, ng, np.zeros(n, bool))
    p_d = (1 - k) * pd(pa, wg, ws, ns, ng, np.ones(n, bool)) + k * pd(pb, wg, ws, ns, ng, np.ones(n, bool))
    cos = np.abs(dot(ws, ns))
    w_s = f * (cos / np.where(p_s > 0, p_s, 1))[:, None]
    ok = p_c > 0      # a lost component sample (no density there) is lost for the mixture
    pdf = np.where(delta, p_d, p_s)
    weight = np.where(delta[:, None], w_c, w_s * ok[:, None])
    ok &= pdf > 0
    return ws, np.where(ok[:, None], weight, 0).astype(np.float32), np.where(ok, pdf, 0.0), delta


def evaluate(wg, ws, ns, ng, m, mode):
    from . import evaluate as ev
    pa, pb, k = _parts(m)
    return ((1 - k)[:, None] * ev(pa, wg, ws, ns, ng, mode) + k[:, None] * ev(pb, wg, ws, ns, ng, mode)).astype(np.float32)


def pdf(wg, ws, ns, ng, m, delta):
    from . import pdf as pd
    pa, pb, k = _parts(m)
    return (1 - k) * pd(pa, wg, ws, ns, ng, delta) + k * pd(pb, wg, ws, ns, ng, delta)


def eval_pdf(wg, ws, ns, ng, m, mode):
    n = len(wg)
    no = np.zeros(n, bool)
    return evaluate(wg, ws, ns, ng, m, mode), pdf(wg, ws, ns, ng, m, no), pdf(ws, wg, ns, ng, m, no)
