"""The collocation NLP in CasADi: built from a transcription's segment constraints, and its
IPOPT solvers (rdip.feedforward.transcription defines the transcriptions and their layout).

Coarse meshes (N <= EXPAND_MAX_SEGMENTS) are one expanded SX graph; finer ones map one
segment's SX function over the mesh (the same rows, far cheaper to build), and give IPOPT the
constraint Jacobian and the Lagrangian's Hessian assembled from one segment's SX derivatives
mapped over the mesh (`_segment_derivatives`; CasADi's own derivatives of the mapped graph cost
~8x more per evaluation).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from rdip.core.model import NX, symbolic

if TYPE_CHECKING:
    from rdip.feedforward.transcription import Transcription

NW = NX + 1  # variables per point: x (7) and u (1)
# Building the expanded (SX) NLP grows faster than linearly with N (2-5 s at N = 300), which
# fine meshes solved in 5-20 warm iterations never earn back; coarse meshes, solved from many
# starts for hundreds of iterations, do (and their results were measured with it; the fixed-T
# refinement asks for the mapped NLP on every rung, `rdip.feedforward.refine`).
EXPAND_MAX_SEGMENTS = 100


@dataclass
class CollocationNLP:
    """The NLP of one transcription on one mesh: CasADi's problem, its energy function, and
    IPOPT solvers of it by (max_iter, warm)."""

    n_segments: int
    n_points: int
    problem: dict
    energy_fn: ca.Function
    _solvers: dict
    expand: bool = True
    # The mapped NLP's derivatives assembled segment by segment (`_segment_derivatives`).
    derivatives: dict | None = None

    def solver(self, max_iter: int, warm: bool | str = False) -> ca.Function:
        if (max_iter, warm) not in self._solvers:
            opts = {
                "ipopt.print_level": 0,
                "print_time": False,
                "ipopt.sb": "yes",
                "ipopt.max_iter": max_iter,
                "ipopt.tol": 1e-10,
                "ipopt.constr_viol_tol": 1e-10,
                "ipopt.acceptable_iter": 0,
                "ipopt.mu_strategy": "monotone",
                "ipopt.linear_solver": "mumps",
                "expand": self.expand,
                **(self.derivatives or {}),
            }
            if warm == "continue":
                # A verified motion of a nearby problem: a small barrier from the start, but no
                # multipliers to warm-start (the library stores none). Measured on the 12
                # continuations to the 10 %-off rig (docs/notes/2026-12-24-motion-library.md):
                # 30-75 % fewer iterations on the large meshes than the refine settings below.
                opts.update(
                    {"ipopt.mu_init": 1e-3, "ipopt.bound_push": 1e-9, "ipopt.bound_frac": 1e-9}
                )
            elif warm:
                opts.update(
                    {
                        "ipopt.mu_init": 1e-5,
                        "ipopt.warm_start_init_point": "yes",
                        "ipopt.warm_start_bound_push": 1e-9,
                        "ipopt.warm_start_mult_bound_push": 1e-9,
                        "ipopt.bound_push": 1e-9,
                        "ipopt.bound_frac": 1e-9,
                    }
                )
            self._solvers[(max_iter, warm)] = ca.nlpsol("collocation", "ipopt", self.problem, opts)
        return self._solvers[(max_iter, warm)]


@functools.cache
def build_nlp(
    tr: Transcription,
    n_segments: int,
    limited: tuple[int, ...],
    f,
    expand: bool = True,
    hull: bool = False,
) -> CollocationNLP:
    P = tr.n_points(n_segments)
    z = ca.MX.sym("z", P * NW + 1)
    p = ca.MX.sym("p", symbolic().p.shape[0] + 2)
    W = ca.reshape(z[:-1], NW, P)
    U, T = W[NX, :], z[-1]
    h = T / n_segments
    if expand:
        F = f.map(P, "serial")(W[:NX, :], U, ca.repmat(p[:-2], 1, P))
        g = tr._segment_constraints(W[:NX, :], U, F, h, limited, hull)
    else:
        # Segment k's points as columns k*(pps+1) ... of one matrix; a shared knot is
        # evaluated by both its segments.
        pps = tr.points_per_segment
        cols = (np.arange(n_segments)[:, None] * pps + np.arange(pps + 1)[None, :]).ravel()
        g = _segment_function(tr, limited, f, hull).map(n_segments, "serial")(
            W[:, cols.tolist()], h, p[:-2]
        )
    # Interleave the per-segment rows so the constraint Jacobian is block-banded.
    g = ca.reshape(g, -1, 1) if g.shape[1] > 1 else g
    energy = tr._energy_quadrature(U, h)
    cost = p[-2] * T + p[-1] * energy
    problem = {"x": z, "p": p, "f": cost, "g": g}
    energy_fn = ca.Function("energy", [z], [energy])
    # Minimum time (hull) keeps CasADi's own derivatives: its results were measured with them.
    derivatives = (
        None if expand or hull else _segment_derivatives(tr, n_segments, limited, f, z, p, g, cost)
    )
    return CollocationNLP(n_segments, P, problem, energy_fn, {}, expand, derivatives)


def _segment_derivatives(tr: Transcription, n_segments: int, limited, f, z, p, g, cost) -> dict:
    """IPOPT's `jac_g` and `hess_lag` for the mapped NLP: one segment's SX Jacobian and
    Lagrangian Hessian (in its points and h), mapped over the mesh, their nonzeros scattered
    (and, for knots shared by two segments and for T, summed) into the NLP's by one constant
    sparse matrix each; the objective's Hessian (only u and T) is the NLP's own, expanded. The same
    derivatives as CasADi's (tests: to 1e-12) at a fraction of the cost per evaluation."""
    N, pps = n_segments, tr.points_per_segment
    n = pps + 1
    nw = NW * n  # one segment's variables: its points, contiguous in z
    nz = z.shape[0]
    seg = _segment_function(tr, limited, f, False)
    ws, hs = ca.SX.sym("w", nw), ca.SX.sym("h")
    ps = ca.SX.sym("p", p.shape[0] - 2)
    rows = seg(ca.reshape(ws, NW, n), hs, ps)
    ms = rows.shape[0]
    lam = ca.SX.sym("lam", ms)
    jac = ca.Function("seg_jac", [ws, hs, ps], [ca.jacobian(rows, ws), ca.jacobian(rows, hs)])
    y = ca.vertcat(ws, hs)
    hess = ca.Function(
        "seg_hess", [ws, hs, ps, lam], [ca.triu(ca.hessian(ca.dot(lam, rows), y)[0])]
    )
    # The objective's Hessian (u and T only), from the NLP's own objective, expanded to SX.
    lf = ca.MX.sym("lam_f")
    hess_cost = ca.Function(
        "cost_hess", [z, p, lf], [ca.triu(ca.hessian(lf * cost, z)[0])]
    ).expand()

    # Segment k's variables start at z index k * pps * NW; h = T / N, so d/dT = d/dh / N.
    W = ca.reshape(z[:-1], NW, -1)
    cols = (np.arange(N)[:, None] * pps + np.arange(n)[None, :]).ravel()
    Wk = ca.reshape(W[:, cols.tolist()], nw, N)
    h = z[-1] / N
    offset = np.arange(N) * pps * NW

    def local_index(i, k):  # segment-local variable i of segment k -> z index and d/dz factor
        return np.where(i == nw, nz - 1, offset[k] + i), np.where(i == nw, 1.0 / N, 1.0)

    # Jacobian: segment k's rows are g[k * ms : (k + 1) * ms].
    sw, sh = jac.sparsity_out(0), jac.sparsity_out(1)
    rw, cw = np.array(sw.get_triplet())
    rh, _ = np.array(sh.get_triplet())
    k_w, k_h = np.repeat(np.arange(N), rw.size), np.repeat(np.arange(N), rh.size)
    j_rows = np.concatenate([k_w * ms + np.tile(rw, N), k_h * ms + np.tile(rh, N)])
    cz, sc = local_index(np.tile(cw, N), k_w)
    j_cols = np.concatenate([cz, np.full(k_h.size, nz - 1)])
    j_scale = np.concatenate([sc, np.full(k_h.size, 1.0 / N)])
    Jw, Jh = jac.map(N, "serial")(Wk, h, p[:-2])
    J = _scatter([Jw, Jh], j_rows, j_cols, j_scale, (g.shape[0], nz))

    # Hessian (upper triangle): segment entries in its points and h, then the objective's.
    sH = hess.sparsity_out(0)
    ra, cb = np.array(sH.get_triplet())
    k_H = np.repeat(np.arange(N), ra.size)
    za, fa = local_index(np.tile(ra, N), k_H)
    zb, fb = local_index(np.tile(cb, N), k_H)
    rc, cc = np.array(hess_cost.sparsity_out(0).get_triplet())
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
    Hseg = hess.map(N, "serial")(Wk, h, p[:-2], ca.reshape(lam_g, ms, N))
    H = _scatter(
        [Hseg, hess_cost(z, p, lam_f)],
        np.concatenate([za, rc]),
        np.concatenate([zb, cc]),
        np.concatenate([fa * fb, np.ones(rc.size)]),
        (nz, nz),
    )
    return {
        "jac_g": ca.Function("nlp_jac_g", [z, p], [g, J], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function(
            "nlp_hess_l",
            [z, p, lam_f, lam_g],
            [H],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        ),
    }


def _scatter(parts, rows, cols, scale, shape) -> ca.MX:
    """The sparse matrix whose (rows[i], cols[i]) entry gets scale[i] times the i-th nonzero of
    `parts` (in order; repeated positions are summed)."""
    local = ca.vertcat(*[ca.sparsity_cast(x, ca.Sparsity.dense(x.nnz(), 1)) for x in parts])
    sp = ca.Sparsity.triplet(shape[0], shape[1], rows.tolist(), cols.tolist())
    keys = np.asarray(sp.get_col()) * shape[0] + np.asarray(sp.row())  # column-major order
    target = np.searchsorted(keys, cols * shape[0] + rows)
    A = ca.DM(
        ca.Sparsity.triplet(sp.nnz(), len(rows), target.tolist(), list(range(len(rows)))), scale
    )
    return ca.sparsity_cast(ca.mtimes(A, local), sp)


@functools.cache
def _segment_function(tr: Transcription, limited: tuple[int, ...], f, hull: bool) -> ca.Function:
    """One segment's constraint rows as an SX function: (points (8, pps+1), h, p) -> rows."""
    n = tr.points_per_segment + 1
    w = ca.SX.sym("w", NW, n)
    h = ca.SX.sym("h")
    p = ca.SX.sym("p", symbolic().p.shape[0])
    F = f(w[:NX, :], w[NX, :], ca.repmat(p, 1, n))
    return ca.Function(
        "segment", [w, h, p], [tr._segment_constraints(w[:NX, :], w[NX, :], F, h, limited, hull)]
    )
