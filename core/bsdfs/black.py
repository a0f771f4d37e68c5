"""A surface that absorbs everything: paths end here (an area light's backing)."""
import numpy as np


def sample(wg, ns, ng, color, ior, u, mode):
    n = len(wg)
    return wg.copy(), np.zeros((n, 3), np.float32), np.zeros(n), np.zeros(n, bool)


def evaluate(wg, ws, ns, ng, color, ior, mode):
    return np.zeros((len(wg), 3), np.float32)


def pdf(wg, ws, ns, ng, color, ior):
    return np.zeros(len(wg))


def eval_pdf(wg, ws, ns, ng, color, ior, mode):
    n = len(wg)
    return np.zeros((n, 3), np.float32), np.zeros(n), np.zeros(n)
