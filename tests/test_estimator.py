"""The state estimator's model (models/estimator.py) against independent numerics (scipy).

The pointwise tests (tests/test_pointwise.py) show the generated C equals CasADi bit for bit and the
50-digit evaluation of the same expressions; these show the expressions compute what they claim:
the fixed scaling-and-squaring exponential equals scipy's expm, the Van Loan Q_d the integral it
stands for, and the Riccati fixed point the solution of scipy's DARE.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from heli_ptc.codegen.exports import build, by_name
from heli_ptc.models import estimator, signals
from heli_ptc.models.scenario import load_vectors

XH, KL = signals.XH, signals.KL


@pytest.fixture(scope="module")
def fns():
    return {n: build(by_name(n), {"cse": True}) for n in ("heli_kf_setup", "heli_kf_riccati")}


def _setup(fns, pp, rate, qa, qd, cp=4096.0, cy=8192.0):
    return [np.array(o).ravel() for o in fns["heli_kf_setup"](pp, 1.0 / rate, qa, qd, cp, cy)]


def _a(pp):
    """A = d model_rhs/d x_hat at 0: CasADi's jacobian, checked against central differences (|error| < 1e-7)."""
    import casadi as ca
    from heli_ptc.models.backend import CasadiBackend as B
    x = ca.SX.sym("x", XH.size)
    rhs = ca.vertcat(*estimator.model_rhs(B, x, [0.0, 0.0], ca.DM(pp)))
    f = ca.Function("f", [x], [rhs])
    a = np.array(ca.Function("j", [x], [ca.jacobian(rhs, x)])(np.zeros(XH.size)))
    h = 1e-6
    fd = np.column_stack([(np.array(f(h * e)) - np.array(f(-h * e))).ravel() / (2 * h) for e in np.eye(XH.size)])
    assert np.max(np.abs(fd - a)) < 1e-7
    return a


@pytest.mark.parametrize("scen", ["scenarios/rig.json", "scenarios/paper.json"])
@pytest.mark.parametrize("rate", [10.0, 1000.0, 5000.0])
def test_discretisation_equals_scipy(root, fns, scen, rate):
    vec = load_vectors(root / scen)
    qa, qd = 1e-6, 1e-4
    ad, qdisc, r = _setup(fns, vec.pp, rate, qa, qd)
    a = _a(vec.pp)
    T = 1.0 / rate
    assert np.allclose(ad.reshape(6, 6, order="F"), sla.expm(a * T), rtol=0, atol=1e-12)
    # Van Loan by scipy's expm
    n = XH.size
    qc = np.diag([0, qa, 0, qa, qd, qd])
    m = np.block([[-a, qc], [np.zeros((n, n)), a.T]]) * T
    e = sla.expm(m)
    qref = e[n:, n:].T @ e[:n, n:]
    qref = 0.5 * (qref + qref.T)
    scale = np.sqrt(np.outer(np.diag(qref), np.diag(qref)))
    assert np.max(np.abs(qdisc.reshape(6, 6, order="F") - qref) / scale) < 1e-9
    assert np.allclose(r, [(2 * np.pi / 4096) ** 2 / 12, (2 * np.pi / 8192) ** 2 / 12], rtol=1e-15)


@pytest.mark.parametrize("rate,qa,qd", [(1000.0, 1e-6, 1e-4), (1000.0, 1e-8, 1e-6), (250.0, 1e-6, 1e-4)])
def test_steady_gain_is_the_dare_solution(root, fns, rate, qa, qd):
    vec = load_vectors(root / "scenarios/rig.json")
    ad, qdisc, r = _setup(fns, vec.pp, rate, qa, qd)
    gain, p, iters = estimator.steady_gain(lambda *a: fns["heli_kf_riccati"](*a), ad, qdisc, r)
    assert 1 < iters < estimator.GAIN_MAX_ITER
    adm, qdm = ad.reshape(6, 6, order="F"), qdisc.reshape(6, 6, order="F")
    c = np.zeros((2, 6))
    c[0, XH.index("theta")] = c[1, XH.index("psi")] = 1.0
    pd = sla.solve_discrete_are(adm.T, c.T, qdm, np.diag(r))
    ld = pd @ c.T @ np.linalg.inv(c @ pd @ c.T + np.diag(r))
    lm = np.array([[gain[KL.index(estimator.kl_slot(s, m))] for m in signals.YM.names] for s in XH.names])
    # per axis: the cross-axis gains are exactly 0 here and round-off in scipy
    for s in XH.names:
        for j, m in enumerate(signals.YM.names):
            i = XH.index(s)
            if abs(ld[i, j]) > 1e-9 * np.max(np.abs(ld[:, j])):
                assert abs(lm[i, j] - ld[i, j]) <= 1e-8 * abs(ld[i, j]), (s, m, lm[i, j], ld[i, j])
            else:
                assert lm[i, j] == 0.0
    # the error dynamics of the prior are stable
    assert np.max(np.abs(np.linalg.eigvals(adm @ (np.eye(6) - ld @ c)))) < 1.0
