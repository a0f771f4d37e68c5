"""The batch loops of core.bsdfs' sample, eval_pdf and pdf: one compiled pass over the
rows, each row dispatched by its material kind (core.bsdfs.dispatch). Vectors are (3, n)
C-contiguous arrays (the transpose of core.geometry's column-major (n, 3) batches), so
every call compiles to one specialisation."""
from ..kernels import njit
from .dispatch import bsdf_eval_pdf, bsdf_pdf, bsdf_sample
from .vec import adjoint_weight, borrowed


@njit
def sample_rows(mt, rows, col, inp, wg, ns, ng, u, mode, adjoint, ws, weight, pdf, delta):
    """`adjoint`: the weights of a light walk's next edge, with Veach's shading-normal
    factor (vec.adjoint_weight) applied; else the BSDF's own f |ws.ns| / pdf."""
    mt = borrowed(mt)      # no reference counts per row (core.bsdfs.vec.borrowed)
    for i in range(len(rows)):
        g, n, gn = (wg[0, i], wg[1, i], wg[2, i]), (ns[0, i], ns[1, i], ns[2, i]), (ng[0, i], ng[1, i], ng[2, i])
        r = bsdf_sample(mt, rows[i], col[0, i], col[1, i], col[2, i], (inp[0, i], inp[1, i], inp[2, i]), g, n, gn, u[0, i], u[1, i], u[2, i], mode)
        c = adjoint_weight(g, (r[0], r[1], r[2]), n, gn) if adjoint else 1.0
        ws[0, i], ws[1, i], ws[2, i] = r[0], r[1], r[2]
        weight[0, i], weight[1, i], weight[2, i] = r[3] * c, r[4] * c, r[5] * c
        pdf[i], delta[i] = r[6], r[7]


@njit
def eval_pdf_rows(mt, rows, col, inp, wg, ws, ns, ng, mode, f, fwd, rev):
    mt = borrowed(mt)      # no reference counts per row (core.bsdfs.vec.borrowed)
    for i in range(len(rows)):
        r = bsdf_eval_pdf(mt, rows[i], col[0, i], col[1, i], col[2, i], (inp[0, i], inp[1, i], inp[2, i]), (wg[0, i], wg[1, i], wg[2, i]),
                          (ws[0, i], ws[1, i], ws[2, i]), (ns[0, i], ns[1, i], ns[2, i]),
                          (ng[0, i], ng[1, i], ng[2, i]), mode)
        f[0, i], f[1, i], f[2, i] = r[0], r[1], r[2]
        fwd[i], rev[i] = r[3], r[4]


@njit
def pdf_rows(mt, rows, col, inp, wg, ws, ns, ng, flag, out):
    mt = borrowed(mt)      # no reference counts per row (core.bsdfs.vec.borrowed)
    for i in range(len(rows)):
        out[i] = bsdf_pdf(mt, rows[i], col[0, i], col[1, i], col[2, i], (inp[0, i], inp[1, i], inp[2, i]), (wg[0, i], wg[1, i], wg[2, i]),
                          (ws[0, i], ws[1, i], ws[2, i]), (ns[0, i], ns[1, i], ns[2, i]),
                          (ng[0, i], ng[1, i], ng[2, i]), flag[i])
