"""The peer benchmark's Drake model (benchmarks/drake_model.py) is rdip's: the CasADi algorithm
replayed on pydrake.symbolic gives rdip's xdot and Jacobians. Skipped without pydrake (CI does
not install Drake; `pip install drake` to run it)."""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

pytest.importorskip("pydrake")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
drake_model = importlib.import_module("drake_model")

from pydrake import symbolic as sym  # noqa: E402

from rdip.core.params import Params  # noqa: E402


@pytest.mark.parametrize(
    "params",
    [Params(), Params().replace(fc1=2e-3, fc2=1e-3)],
    ids=["paper", "coulomb"],  # with Coulomb friction the tanh terms are translated too
)
def test_translated_dynamics_and_jacobians_equal_rdips(params):
    system = drake_model.rdip_system(params)
    f_err, jac_err = drake_model.dynamics_check(system, params, n=50)
    assert f_err < 1e-12
    assert jac_err < 1e-12


def test_every_translated_operation_evaluates_as_casadi_does():
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    exprs = [
        a + b, a - b, a * b, a / b, -a, a**2, 2 * a, 1 / a, ca.sqrt(b), ca.exp(a), ca.log(b),
        ca.fabs(a), ca.sin(a), ca.cos(a), ca.tan(a), ca.asin(a / 2), ca.acos(a / 2),
        ca.atan(a), ca.sinh(a), ca.cosh(a), ca.tanh(a), a**b, a**3.5, ca.atan2(a, b),
        ca.fmin(a, b), ca.fmax(a, b), ca.SX(3.25),
    ]  # fmt: skip
    f = ca.Function("f", [a, b], [ca.vertcat(*exprs)])
    va, vb = sym.Variable("a"), sym.Variable("b")
    (out,) = drake_model.casadi_to_drake(f, [[va], [vb]])
    for x, y in ((0.7, 1.9), (1.3, 0.4)):
        env = {va: x, vb: y}
        got = np.array([e.Evaluate(env) for e in out])
        np.testing.assert_allclose(got, np.asarray(f(x, y)).ravel(), rtol=1e-14, atol=1e-14)
    assert math.isclose(out[-1].Evaluate(), 3.25)


def test_sparse_functions_are_refused():
    a = ca.SX.sym("a", 2)
    f = ca.Function("f", [a], [ca.diag(a)])
    with pytest.raises(ValueError, match="sparse"):
        drake_model.casadi_to_drake(f, [[sym.Variable("a0"), sym.Variable("a1")]])
