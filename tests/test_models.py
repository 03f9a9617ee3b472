"""The symbolic model: plant forms agree, parameter sets and their provenance,
hover voltages, the psi family and its freeze, reference derivatives."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from heli_ptc.models import params, plant, reference, signals
from heli_ptc.models.backend import CasadiBackend as B
from heli_ptc.models.timing import psi_frozen

SETS = ("quanser", "seed-table")


def _pp(name, yaw_inertia=0):
    pp = np.zeros(signals.PP.size)
    vals = params.plant_values(name)
    for k in params.PLANT_PARAM_NAMES:
        pp[signals.PP.index(k)] = vals[k]
    pp[signals.PP.index("V_max_p")] = params.RIG["V_max_p"].value
    pp[signals.PP.index("V_max_y")] = params.RIG["V_max_y"].value
    pp[signals.PP.index("yaw_inertia")] = yaw_inertia
    return pp


@pytest.fixture(scope="module")
def plant_funcs():
    z, v, pp = ca.SX.sym("z", 4), ca.SX.sym("v", 2), ca.SX.sym("pp", signals.PP.size)
    f59 = ca.Function("f59", [z, v, pp], [ca.vertcat(*plant.rhs(B, z, v, pp))])
    tau = plant.torques(v, pp)
    f511 = ca.Function("f511", [z, v, pp], [ca.vertcat(*plant.rhs_control_oriented(B, z, tau, pp))])
    kinv = ca.Function("kinv", [v, pp], [ca.vertcat(*plant.k_inverse(v, pp))])
    return f59, f511, kinv


@pytest.mark.parametrize("pset", SETS)
def test_plant_equals_control_oriented_form(plant_funcs, pset):
    f59, f511, _ = plant_funcs
    rng = np.random.default_rng(7)
    pp = _pp(pset, yaw_inertia=0)
    for _ in range(500):
        z = rng.uniform([-1.4, -6, -6, -6], [1.4, 6, 6, 6])
        v = rng.uniform([-23.9, -14.9], [23.9, 14.9])  # inside the clip
        a = np.array(f59(z, v, pp)).ravel()
        b = np.array(f511(z, v, pp)).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * (1 + np.abs(a).max()))


def test_lagrangian_yaw_inertia_differs_only_in_yaw(plant_funcs):
    f59, _, _ = plant_funcs
    z, v = np.array([0.3, 0.5, 0.1, -0.7]), np.array([5.0, 2.0])
    a = np.array(f59(z, v, _pp("quanser", 0))).ravel()
    b = np.array(f59(z, v, _pp("quanser", 1))).ravel()
    np.testing.assert_array_equal(a[:3], b[:3])
    vals = params.plant_values("quanser")
    ratio = vals["J_y"] / (vals["J_y"] + vals["m_h"] * vals["l_cm"] ** 2 * math.cos(z[signals.Z.index("theta")]) ** 2)
    assert b[3] == pytest.approx(a[3] * ratio, rel=1e-12)


def test_amplifier_clip(plant_funcs):
    f59, _, _ = plant_funcs
    pp = _pp("quanser")
    z = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(np.array(f59(z, [100.0, -100.0], pp)), np.array(f59(z, [24.0, -15.0], pp)))


def test_parameter_sets_and_provenance():
    assert params.DEFAULT_PARAMETER_SET == "quanser"
    assert set(params.PARAMETER_SETS) == set(SETS)
    for name in SETS:
        s = params.parameter_set(name)
        assert tuple(s) == params.PLANT_PARAM_NAMES
        for k, p in s.items():
            assert p.unit and p.source, (name, k)
            assert math.isfinite(p.value) and p.value > 0, (name, k)
    q, t = params.parameter_set("quanser"), params.parameter_set("seed-table")
    assert all("Quanser" in p.source or k == "g" for k, p in q.items())
    assert all("Table 5.1" in p.source for p in t.values())
    # the table shifts three K by one row (docs/rig-facts.md)
    assert (q["K_pp"].value, q["K_yy"].value, q["K_py"].value) == (0.204, 0.072, 0.0068)
    assert (t["K_pp"].value, t["K_yy"].value, t["K_py"].value) == (0.072, 0.0068, 0.204)
    assert q["K_yp"].value == t["K_yp"].value == 0.0219
    with pytest.raises(ValueError, match="unknown parameter set"):
        params.parameter_set("nope")


def test_hover_voltages_and_det_k(plant_funcs):
    f59, _, kinv = plant_funcs
    dets = {}
    for name in SETS:
        v = params.plant_values(name)
        dets[name] = v["K_pp"] * v["K_yy"] - v["K_py"] * v["K_yp"]
        mgl = v["m_h"] * v["g"] * v["l_cm"]
        assert mgl == pytest.approx(2.53, abs=0.01)
        volts = np.array(kinv([mgl, 0.0], _pp(name))).ravel()
        # hover at theta = 0 (level, at rest) is an equilibrium of (5.9)-(5.10) under K^-1 [m g l, 0]
        zdot = np.array(f59([0, 0, 0, 0], volts, _pp(name))).ravel()
        if abs(volts[0]) <= 24 and abs(volts[1]) <= 15:
            np.testing.assert_allclose(zdot, 0.0, atol=1e-12)
        if name == "quanser":
            assert volts[0] == pytest.approx(12.5, abs=0.2)
            assert volts[1] == pytest.approx(-3.8, abs=0.1)
        else:
            # the table as printed: the pitch motor alone needs ~35 V (beyond the 24 V amplifier)
            assert mgl / v["K_pp"] == pytest.approx(35.0, abs=0.5)
    assert dets["quanser"] == pytest.approx(0.0145, abs=1e-4)
    assert dets["seed-table"] == pytest.approx(-0.0040, abs=1e-4)


# --- psi(t, tp) ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def psi_func():
    t, tp, ts, kind, m = (ca.SX.sym(n) for n in ("t", "tp", "ts", "kind", "m"))
    psi, psi_dot = psi_frozen(B, t, tp, ts, kind, m)
    return ca.Function("psi", [t, tp, ts, kind, m], [psi, psi_dot])


def _closed(kind, t, tp, m):
    return (tp / (tp - t), 1.0 / (tp - t), (tp / (tp - t)) ** m)[kind]


@pytest.mark.parametrize("kind", [0, 1, 2])
def test_psi_family_closed_form_and_derivative(psi_func, kind):
    rng = np.random.default_rng(kind)
    tt, tpp, mm = sp.symbols("t tp m", positive=True)
    expr = (tpp / (tpp - tt), 1 / (tpp - tt), (tpp / (tpp - tt)) ** mm)[kind]
    dexpr = sp.lambdify((tt, tpp, mm), sp.diff(expr, tt))
    for _ in range(200):
        tp = rng.uniform(0.5, 20.0)
        ts = tp * rng.uniform(0.5, 0.999)
        m = rng.uniform(1.0, 4.0)
        t = rng.uniform(0.0, ts * 0.999)
        psi, psid = (float(x) for x in psi_func(t, tp, ts, kind, m))
        assert psi == pytest.approx(_closed(kind, t, tp, m), rel=1e-13)
        assert psid == pytest.approx(dexpr(t, tp, m), rel=1e-12)
        h = 1e-6 * (tp - t)
        fd = (_closed(kind, t + h, tp, m) - _closed(kind, t - h, tp, m)) / (2 * h)
        assert psid == pytest.approx(fd, rel=1e-6)


@pytest.mark.parametrize("kind", [0, 1, 2])
def test_psi_frozen_after_ts_and_finite_everywhere(psi_func, kind):
    tp, ts, m = 10.0, 9.9, 2.0
    held = _closed(kind, ts, tp, m)
    for t in (ts, np.nextafter(ts, np.inf), 9.95, tp, np.nextafter(tp, np.inf), 11.0, 1e3, 1e9):
        psi, psid = (float(x) for x in psi_func(t, tp, ts, kind, m))
        assert psi == pytest.approx(held, rel=1e-14), t
        assert psid == 0.0, t
    for t in np.linspace(0.0, 100.0, 10_001):
        psi, psid = (float(x) for x in psi_func(t, tp, ts, kind, m))
        assert math.isfinite(psi) and math.isfinite(psid) and psi > 0 and psid >= 0
    if kind != 1:
        assert float(psi_func(0.0, tp, ts, kind, m)[0]) == 1.0  # psi(0) = 1


# --- reference ----------------------------------------------------------------------------------

def test_reference_derivatives_are_analytic():
    t, refp = ca.SX.sym("t"), ca.SX.sym("refp", 6)
    f = ca.Function("ref", [t, refp], [ca.vertcat(*reference.reference(B, t, refp))])
    rng = np.random.default_rng(3)
    for _ in range(300):
        tt = rng.uniform(0.0, 50.0)
        p = rng.uniform([-1, 0, -0.5, -3, 0, -1], [1, 2, 0.5, 3, 2, 1])
        r = np.array(f(tt, p)).ravel()
        for k in (0, 3):
            a, fr, off = p[k:k + 3]
            w = 2 * math.pi * fr
            exp = [a * math.sin(w * tt) + off, a * w * math.cos(w * tt), -a * w * w * math.sin(w * tt)]
            np.testing.assert_allclose(r[k:k + 3], exp, rtol=1e-12, atol=1e-12 * (1 + abs(a) * (1 + w * w)))
