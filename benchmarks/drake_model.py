"""rdip's one model definition (rdip.core.model, CasADi SX) as a Drake system, for the peer
benchmark (benchmarks/bench_drake.py). Drake is no dependency of rdip, so this lives here.

The equations are not typed again: `casadi_to_drake` replays the algorithm of a CasADi SX
Function (its instruction list: inputs, constants, unary and binary operations, outputs) on
pydrake.symbolic expressions, and `rdip_system` wraps the translated xdot = f(x, u, p) with the
rig's parameters filled in as a `SymbolicVectorSystem`, whose AutoDiff derivatives are exact.
`dynamics_check` compares the system's xdot and Jacobians with rdip's at random states.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence

import casadi as ca
import numpy as np
from pydrake import symbolic as sym
from pydrake.systems.primitives import SymbolicVectorSystem

from rdip.core.model import NX, STATE_NAMES, dynamics, linearize, symbolic
from rdip.core.params import Params

# CasADi's atomic operations and their pydrake.symbolic counterparts (the ones rdip's model
# uses, and the usual others, so that a changed model still translates or fails loudly).
_UNARY = {
    ca.OP_ASSIGN: lambda a: a,
    ca.OP_NEG: operator.neg,
    ca.OP_SQ: lambda a: a * a,
    ca.OP_TWICE: lambda a: 2 * a,
    ca.OP_INV: lambda a: 1 / a,
    ca.OP_SQRT: sym.sqrt,
    ca.OP_EXP: sym.exp,
    ca.OP_LOG: sym.log,
    ca.OP_FABS: sym.abs,
    ca.OP_SIN: sym.sin,
    ca.OP_COS: sym.cos,
    ca.OP_TAN: sym.tan,
    ca.OP_ASIN: sym.asin,
    ca.OP_ACOS: sym.acos,
    ca.OP_ATAN: sym.atan,
    ca.OP_SINH: sym.sinh,
    ca.OP_COSH: sym.cosh,
    ca.OP_TANH: sym.tanh,
}
_BINARY = {
    ca.OP_ADD: operator.add,
    ca.OP_SUB: operator.sub,
    ca.OP_MUL: operator.mul,
    ca.OP_DIV: operator.truediv,
    ca.OP_POW: sym.pow,
    ca.OP_CONSTPOW: sym.pow,
    ca.OP_ATAN2: sym.atan2,
    ca.OP_FMIN: sym.min,
    ca.OP_FMAX: sym.max,
}
_OP_NAMES = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}


def casadi_to_drake(f: ca.Function, inputs: Sequence[Sequence]) -> list[np.ndarray]:
    """Evaluate the SX Function `f` on pydrake.symbolic values by replaying its algorithm.

    inputs: one sequence per input of `f`, of its nonzero count (Variables, Expressions or
    floats; floats fold into constants). Returns one object array per output, of its nonzero
    count, of sym.Expression. Dense inputs and outputs only (rdip's model has no other).
    """
    for i in range(f.n_in()):
        if not f.sparsity_in(i).is_dense() or len(inputs[i]) != f.nnz_in(i):
            raise ValueError(f"input {i}: expected {f.nnz_in(i)} dense values")
    for j in range(f.n_out()):
        if not f.sparsity_out(j).is_dense():
            raise ValueError(f"output {j} of {f.name()} is sparse")
    work: list = [None] * f.sz_w()
    out = [np.empty(f.nnz_out(j), dtype=object) for j in range(f.n_out())]
    for k in range(f.n_instructions()):
        op, o, i = f.instruction_id(k), f.instruction_output(k), f.instruction_input(k)
        if op == ca.OP_CONST:
            work[o[0]] = sym.Expression(f.instruction_constant(k))
        elif op == ca.OP_INPUT:  # i = (input, nonzero)
            work[o[0]] = sym.Expression(inputs[i[0]][i[1]])
        elif op == ca.OP_OUTPUT:  # o = (output, nonzero)
            out[o[0]][o[1]] = work[i[0]]
        elif op in _UNARY:
            work[o[0]] = _UNARY[op](work[i[0]])
        elif op in _BINARY:
            work[o[0]] = _BINARY[op](work[i[0]], work[i[1]])
        else:
            raise NotImplementedError(f"CasADi operation {_OP_NAMES.get(op, op)} not translated")
    # Outputs CasADi knows to be structurally constant have no instruction: 0 there.
    for arr in out:
        arr[[e is None for e in arr]] = sym.Expression(0.0)
    return out


def rdip_system(params: Params) -> SymbolicVectorSystem:
    """rdip's xdot = f(x, u, p) at `params` as a continuous SymbolicVectorSystem: state x (7,)
    in rdip's order [rad, rad/s, rad s], input u = theta_ddot (1,) [rad/s^2], no output."""
    x = np.array([sym.Variable(n) for n in STATE_NAMES])
    u = np.array([sym.Variable("u")])
    (xdot,) = casadi_to_drake(symbolic().f, [x, u, params.vector()])
    return SymbolicVectorSystem(state=x, input=u, dynamics=xdot)


def dynamics_check(system: SymbolicVectorSystem, params: Params, n: int = 200, seed: int = 0):
    """Largest differences between the Drake system and rdip at `n` random (x, u): angles in
    [-2 pi, 2 pi] rad, rates in [-20, 20] rad/s, u in [-70, 70] rad/s^2.

    Returns (xdot error, Jacobian error), each max |Drake - rdip| / max(1, max |rdip|) over
    all states and draws; the Jacobian [A B] (7, 8) from Drake's AutoDiffXd system, what
    DirectCollocation differentiates.
    """
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

    rng = np.random.default_rng(seed)
    xs = np.column_stack(
        [rng.uniform(-2 * math.pi, 2 * math.pi, (n, 3)), rng.uniform(-20, 20, (n, 4))]
    )
    us = rng.uniform(-70, 70, n)
    ad = system.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    port = ad.get_input_port(0)
    f_err = jac_err = 0.0
    for x, u in zip(xs, us, strict=True):
        xu = InitializeAutoDiff(np.append(x, u))
        ctx.SetContinuousState(xu[:NX])
        port.FixValue(ctx, xu[NX:])
        xdot = ad.EvalTimeDerivatives(ctx).CopyToVector()
        f_drake, jac_drake = ExtractValue(xdot).ravel(), ExtractGradient(xdot)
        f_rdip = dynamics(x, u, params)
        A, B = linearize(x, u, params)
        jac_rdip = np.hstack([A, B])
        f_err = max(f_err, _relative(f_drake, f_rdip))
        jac_err = max(jac_err, _relative(jac_drake, jac_rdip))
    return f_err, jac_err


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))
