"""Output-error simulation of a reduced model over a record, with forward sensitivities.

Between consecutive samples t_k, t_{k+1} the input is linear from u_a[k] to u_b[k] (u_a = u_b is
the rig's 1 kHz sample-and-hold); the package's RK4 (`rdip.core.integrate.rk4`) with `substeps`
steps per interval, built in CasADi from the model's right-hand side (`ReducedModel.f`). The sensitivities S = dx/dz are propagated
with the exact derivative of the discrete step (CasADi AD of the same expression):

    x_{k+1} = F(x_k, z_p),    S_{k+1} = dF/dx S_k + [dF/dz_p, 0],    S_0 = [0, E_q]

Decision vector layout:
    z = [ z_p (one per free parameter; value = p_scale * z_p), z_q (free initial state entries) ]

The step is rolled `CHUNK` samples at a time by a CasADi `mapaccum`, compiled to native code
when a C compiler is available (else CasADi's virtual machine: same numbers, ~20x slower).
A record of any length is a sequence of chunks; the last is padded with zero-length steps,
which leave x and S unchanged.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from rdip.core.compiled import native
from rdip.core.integrate import rk4
from rdip.core.interpolants import linear
from rdip.core.model import NP
from rdip.identify.reduced import ReducedModel

CHUNK = 500


@functools.cache
def _step(model: ReducedModel, substeps: int) -> ca.Function:
    f = model.f
    x0 = ca.SX.sym("x0", model.nx)
    ua, ub, h = ca.SX.sym("ua"), ca.SX.sym("ub"), ca.SX.sym("h")
    p = ca.SX.sym("p", NP)
    x = rk4(lambda z, s: f(z, linear(ua, ub, s), p), x0, h, substeps)
    return ca.Function(f"ident_{model.name}_step_{substeps}", [x0, ua, ub, h, p], [x])


class Rollout:
    """Simulation with sensitivities for one model and one choice of free entries.

    `free_params`: indices into Params.vector(); `free_states`: indices into the model state.
    """

    def __init__(
        self,
        model: ReducedModel,
        free_params: tuple[int, ...] = (),
        free_states: tuple[int, ...] = (),
        substeps: int = 2,
    ):
        self.model = model
        self.free_params = tuple(free_params)
        self.free_states = tuple(free_states)
        self.nz = len(self.free_params) + len(self.free_states)
        self._chunk = _chunk_function(model, self.free_params, self.nz, substeps)

    def run(
        self,
        z: np.ndarray,
        p_base: np.ndarray,
        p_scale: np.ndarray,
        x_base: np.ndarray,
        t: np.ndarray,
        u_a: np.ndarray,
        u_b: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """States X (K, nx) and sensitivities S (K, nx, nz) at the sample times t (K,).
        u_a, u_b: (K-1,) input at the start / end of each interval (u_b None: sample-and-hold)."""
        nx, nz, nfp = self.model.nx, self.nz, len(self.free_params)
        z = np.asarray(z, dtype=float).reshape(nz)
        p = np.asarray(p_base, dtype=float).copy()
        x0 = np.asarray(x_base, dtype=float).copy()
        for k, i in enumerate(self.free_states):
            x0[i] = z[nfp + k]
        S0 = np.zeros((nx, nz))
        for k, i in enumerate(self.free_states):
            S0[i, nfp + k] = 1.0
        t = np.asarray(t, dtype=float)
        n = t.size - 1
        ua = np.asarray(u_a, dtype=float).reshape(-1)[:n]
        ub = ua if u_b is None else np.asarray(u_b, dtype=float).reshape(-1)[:n]
        h = np.diff(t)
        pad = (-n) % CHUNK
        ua, ub, h = (np.concatenate([v, np.zeros(pad)]) for v in (ua, ub, h))
        xa = np.concatenate([x0, S0.ravel(order="F")])
        out = np.empty((n + pad + 1, xa.size))
        out[0] = xa
        zp = z[:nfp]
        for c in range((n + pad) // CHUNK):
            sl = slice(c * CHUNK, (c + 1) * CHUNK)
            block = self._chunk(xa, ua[sl], ub[sl], h[sl], zp, p, np.asarray(p_scale, float))
            block = np.asarray(block).reshape(CHUNK, xa.size)
            out[1 + c * CHUNK : 1 + (c + 1) * CHUNK] = block
            xa = block[-1]
        out = out[: n + 1]
        X = out[:, :nx]
        S = out[:, nx:].reshape(n + 1, nz, nx).transpose(0, 2, 1)
        return X, S


@functools.cache
def _chunk_function(model: ReducedModel, free_params: tuple[int, ...], nz: int, substeps: int):
    nx, nfp = model.nx, len(free_params)
    x = ca.SX.sym("x", nx)
    S = ca.SX.sym("S", nx, nz)
    zp = ca.SX.sym("zp", nfp)
    ua, ub, h = ca.SX.sym("ua"), ca.SX.sym("ub"), ca.SX.sym("h")
    pb, ps = ca.SX.sym("pb", NP), ca.SX.sym("ps", NP)
    parts = [pb[i] for i in range(NP)]
    for k, i in enumerate(free_params):
        parts[i] = ps[i] * zp[k]
    xn = _step(model, substeps)(x, ua, ub, h, ca.vertcat(*parts))
    Sn = ca.jacobian(xn, x) @ S
    if nfp:
        Sn = Sn + ca.horzcat(ca.jacobian(xn, zp), ca.SX.zeros(nx, nz - nfp))
    tag = f"{model.name}_{substeps}_{'_'.join(map(str, free_params)) or 'none'}_{nz}"
    step = ca.Function(
        f"ident_aug_{tag}",
        [ca.vertcat(x, ca.vec(S)), ua, ub, h, zp, pb, ps],
        [ca.vertcat(xn, ca.vec(Sn))],
    )
    acc = step.mapaccum(f"ident_acc_{tag}", CHUNK, [0], [0])
    xa_ = ca.MX.sym("xa", nx + nx * nz)
    u_a, u_b, h_ = (ca.MX.sym(s, 1, CHUNK) for s in ("ua", "ub", "h"))
    zp_, pb_, ps_ = ca.MX.sym("zp", nfp), ca.MX.sym("pb", NP), ca.MX.sym("ps", NP)
    rep = [ca.repmat(v, 1, CHUNK) for v in (zp_, pb_, ps_)]
    chunk = ca.Function(
        f"ident_chunk_{tag}",
        [xa_, u_a, u_b, h_, zp_, pb_, ps_],
        [acc(xa_, u_a, u_b, h_, *rep)],
    )
    fast = native(chunk)
    if fast is not None:
        return fast

    def interpreted(xa, ua, ub, h, zp, pb, ps):
        return np.asarray(chunk(xa, ua[None, :], ub[None, :], h[None, :], zp, pb, ps)).ravel("F")

    return interpreted


def simulate(
    model: ReducedModel,
    x0: np.ndarray,
    t: np.ndarray,
    u_a: np.ndarray,
    u_b: np.ndarray | None = None,
    p: np.ndarray | None = None,
    substeps: int = 2,
) -> np.ndarray:
    """States at the sample times t (K,) from x0 (nx,) under the input u_a/u_b (K-1,)
    [rad/s^2] (u_b None: sample-and-hold); p = Params.vector() (default: the paper's rig).
    Returns (K, nx)."""
    from rdip.core.params import Params

    p = Params().vector() if p is None else np.asarray(p, dtype=float)
    X, _ = Rollout(model, substeps=substeps).run(np.zeros(0), p, np.ones_like(p), x0, t, u_a, u_b)
    return X
