"""The Rosenbrock tableaus of models/rosenbrock.py reach their order, also on a stiff problem, and so does
the dense output; RODAS4's order reduction on the stiff problem (why the generated step is RODAS5P).

Test problem (non-autonomous, nonlinear, Prothero-Robinson in its second component):
    y1' = -2 t y1^2 + 0.1 y2,   y2' = lam (y2 - cos t) - sin t,   y(0) = (1, 1)
integrated with the exact Jacobian and f_t; errors against the same method at 4000 steps.
"""

from __future__ import annotations

import numpy as np
import pytest
from heli_ptc.models import rosenbrock as R


def _problem(lam: float):
    def f(t, y):
        return [-2 * t * y[0] ** 2 + 0.1 * y[1], lam * (y[1] - np.cos(t)) - np.sin(t)]

    def jac(t, y):
        return np.array([[-4 * t * y[0], 0.1], [0.0, lam]])

    def f_t(t, y):
        return np.array([-2 * y[0] ** 2, lam * np.sin(t) - np.cos(t)])

    return f, jac, f_t


def _step(tab, lam, t, h, y):
    f, jac, f_t = _problem(lam)
    solve, _ = R.lu_solver((np.eye(2) / (tab.gamma * h) - jac(t, y)).tolist())
    yn, err, ks = R.step(tab, f, f_t(t, y), f(t, y), t, h, list(y), lambda b: solve(list(b)))
    return np.array(yn, dtype=float), ks


def _run(tab, lam, n, t_end=1.0):
    y = np.array([1.0, 1.0])
    h = t_end / n
    for k in range(n):
        y, _ = _step(tab, lam, k * h, h, y)
    return y


def _orders(tab, lam):
    ref = _run(tab, lam, 4000)
    errs = [np.abs(_run(tab, lam, n) - ref).max() for n in (20, 40, 80)]
    return [float(np.log2(a / b)) for a, b in zip(errs[:-1], errs[1:], strict=True)]


@pytest.mark.parametrize("name", sorted(R.METHODS))
@pytest.mark.parametrize("lam", [-1.0, -1e4])
def test_order(name, lam):
    tab = R.METHODS[name]
    p = _orders(tab, lam)
    if name == "rodas4" and lam < -100:
        # Prothero-Robinson order reduction: RODAS4 drops to order 1 on the stiff problem (measured 1.0, 1.0)
        assert max(p) < 1.5, p
    else:
        assert min(p) > tab.order - 0.3, p


@pytest.mark.parametrize("name", ["rodas4p", "rodas5p"])
def test_dense_output_order(name):
    """Local error of the dense output at theta = 0.3: O(h^4) at least (measured 4.0 and 4.0-4.8)."""
    tab = R.METHODS[name]
    errs = []
    for h in (0.1, 0.05, 0.025):
        y0 = np.array([1.0, 1.0])
        yn, ks = _step(tab, -1e4, 0.0, h, y0)
        mid = np.array(R.dense_eval(0.3, y0, yn, R.dense_terms(tab, ks)))
        y, m = y0, 2000  # the same method at h*0.3/m
        for k in range(m):
            y, _ = _step(tab, -1e4, k * 0.3 * h / m, 0.3 * h / m, y)
        errs.append(np.abs(mid - y).max())
    p = [np.log2(a / b) for a, b in zip(errs[:-1], errs[1:], strict=True)]
    assert min(p) > 3.7, (errs, p)


def test_dense_output_ends():
    """theta = 0 gives x, theta = 1 gives x_next (to rounding)."""
    tab = R.METHOD
    y0 = np.array([1.0, 1.0])
    yn, ks = _step(tab, -50.0, 0.0, 0.05, y0)
    terms = R.dense_terms(tab, ks)
    assert np.allclose(R.dense_eval(0.0, y0, yn, terms), y0, rtol=0, atol=1e-15)
    assert np.allclose(R.dense_eval(1.0, y0, yn, terms), yn, rtol=0, atol=1e-15)


@pytest.mark.parametrize("order", [None, (6, 4, 5, 9, 0, 2, 8, 10, 7, 1, 3), (10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0)])
def test_lu_solver_solves(order):
    """In any elimination order: the solve is m's, and the pivots u[i][i] multiply to det(m)."""
    rng = np.random.default_rng(1)
    m = rng.normal(size=(11, 11)) + 11 * np.eye(11)
    b = rng.normal(size=11)
    solve, u = R.lu_solver(m.tolist(), order)
    assert np.allclose(np.array(solve(list(b)), dtype=float), np.linalg.solve(m, b), rtol=1e-12, atol=1e-14)
    assert np.isclose(np.prod([u[i][i] for i in range(11)]), np.linalg.det(m), rtol=1e-12)


def test_lu_solver_rejects_a_non_permutation():
    with pytest.raises(ValueError, match="order"):
        R.lu_solver(np.eye(3).tolist(), (0, 0, 2))


def test_closed_loop_order_reduces_fill():
    """The closed loop's order (approximate minimum degree) leaves fewer structural nonzeros in U."""
    import casadi as ca
    from heli_ptc.models import closedloop, signals
    from heli_ptc.models.backend import CasadiBackend

    order = R.closed_loop_order()
    assert sorted(order) == list(range(11))
    syms = [ca.SX.sym(n, k) for n, k in (("t", 1), ("x", 11), ("refp", signals.REFP.size), ("pc", signals.PC.size),
                                         ("pp", signals.PP.size), ("pt", signals.PP.size), ("mode", 2))]
    t, x, refp, pc, pp, pt, mode = syms
    rhs = ca.vertcat(*closedloop.rhs(CasadiBackend, t, x, refp, pc, pp, pt, t_regime=t, mode=mode))
    nz = ca.jacobian(rhs, x).sparsity()
    entry = ca.SX.sym("j", 11, 11)
    e = [[entry[i, j] if nz.has_nz(i, j) or i == j else 0.0 for j in range(11)] for i in range(11)]

    def upper_nonzeros(o):
        _, u = R.lu_solver(e, o)
        pos = {k: a for a, k in enumerate(o or range(11))}
        return sum(not ca.SX(u[i][j]).is_zero() for i in range(11) for j in range(11) if pos[j] > pos[i])

    assert upper_nonzeros(order) < upper_nonzeros(None)
