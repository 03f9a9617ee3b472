"""Pointwise equality of every export: generated C == CasADi evaluator, bit for bit;
and generated C vs the 50-digit SymPy/mpmath evaluation of the same models/, in ulps.

Points (seeded) cover: t from 0 to far past t_p, including exactly 0, t_s, the
double just below t_s, t_p and 1000 t_p; large tracking errors; saturated
constraints (|sigma| >> q, |u| >> q_p, voltages beyond the amplifier clip);
every psi_kind and input_path; yaw_inertia 0 and 1; both parameter sets;
positive rho estimates.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from heli_ptc.codegen.exports import EXPORTS, JAC_LAYOUT, NJAC
from heli_ptc.models import params, signals

N_POINTS = 10_000
N_MP = int(os.environ.get("HELI_N_MP", "1000"))
SEED = int(os.environ.get("HELI_SEED", "20240611"))

PC, PP = signals.PC, signals.PP


def _pc(rng, n):
    pc = np.zeros((n, PC.size))

    def put(name, x):
        pc[:, PC.index(name)] = x

    for g in ("gamma1", "gamma2", "gamma3", "gamma4"):
        put(g, rng.uniform(0.5, 20.0, n))
    for a in ("a1", "a2"):
        put(a, rng.uniform(0.5, 3.0, n))
    for k, dim in (("xi1", 3), ("xi2", 2)):
        a = rng.normal(size=(n, dim, dim))
        xi = np.einsum("nij,nkj->nik", a, a) * 0.1 + 0.01 * np.eye(dim)
        for i in range(dim):
            for j in range(dim):
                put(f"{k}_{i}{j}", xi[:, i, j])
    put("ups1", rng.uniform(1e-3, 0.1, n))
    put("ups2", rng.uniform(1e-3, 0.1, n))
    # bounds: sometimes tiny so that tanh saturates hard
    for q in ("q1", "qp", "q2", "qy"):
        put(q, np.where(rng.random(n) < 0.2, rng.uniform(0.05, 0.5, n), rng.uniform(1.0, 30.0, n)))
    tp = rng.uniform(0.5, 20.0, n)
    frac = np.where(rng.random(n) < 0.2, 1.0 - 10.0 ** rng.uniform(-6, -2, n), rng.uniform(0.0, 0.999, n))
    put("tp", tp)
    put("ts", tp * frac)
    put("psi_kind", rng.integers(0, 3, n))
    put("psi_m", rng.uniform(1.0, 4.0, n))
    put("input_path", rng.integers(0, 3, n))
    return pc


def _pp(rng, n):
    pp = np.zeros((n, PP.size))
    sets = [params.plant_values(s) for s in ("quanser", "seed-table")]
    which = rng.integers(0, 2, n)
    for name in params.PLANT_PARAM_NAMES:
        pp[:, PP.index(name)] = np.where(which == 0, sets[0][name], sets[1][name])
    pp[:, PP.index("V_max_p")] = params.RIG["V_max_p"].value
    pp[:, PP.index("V_max_y")] = params.RIG["V_max_y"].value
    pp[:, PP.index("yaw_inertia")] = rng.integers(0, 2, n)
    return pp


def _times(rng, pc):
    n = pc.shape[0]
    tp, ts = pc[:, PC.index("tp")], pc[:, PC.index("ts")]
    t = rng.uniform(0.0, 1.5, n) * tp
    k = rng.integers(0, 8, n)
    t = np.where(k == 0, ts, t)
    t = np.where(k == 1, tp, t)
    t = np.where(k == 2, 1000.0 * tp, t)
    t = np.where(k == 3, np.nextafter(ts, -np.inf), t)
    t = np.where(k == 4, 0.0, t)
    t = np.where(k == 5, rng.uniform(0.9, 1.0, n) * ts, t)
    return t


def _z(rng, n):
    z = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-8, 8, n),
                         rng.uniform(-7, 7, n), rng.uniform(-8, 8, n)])
    small = rng.random(n) < 0.3  # near the reference: unsaturated sigma
    z[small] *= 1e-3
    return z


def _refp(rng, n):
    return np.column_stack([rng.uniform(-1, 1, n), rng.uniform(0, 2, n), rng.uniform(-0.5, 0.5, n),
                            rng.uniform(-3, 3, n), rng.uniform(0, 2, n), rng.uniform(-1, 1, n)])


def _est(rng, n):
    phi = rng.uniform(-60, 60, (n, 5)) * np.where(rng.random((n, 1)) < 0.5, 1.0, 0.01)
    rho = 10.0 ** rng.uniform(-2.5, 0.5, (n, 2))
    return np.column_stack([phi, rho])


def _kv(rng, n):
    """Scenario value vectors (models/scenario.py KV): every key's elements drawn within its range."""
    from heli_ptc.models import scenario

    kv = np.zeros((n, scenario.KV.size))
    for k in scenario.SCHEMA:
        off = scenario.KV_OFFSET[k.path]
        if off < 0:
            continue
        m = {"vector": k.n, "matrix": k.n * k.n}.get(k.kind, 1)
        if k.kind == "enum":
            kv[:, off] = rng.integers(0, len(k.choices), n)
        elif k.kind == "bool":
            kv[:, off] = rng.integers(0, 2, n)
        else:
            lo = max(k.lo, -1e3)
            hi = min(k.hi, lo + 2e3)
            x = rng.uniform(lo, hi, (n, m))
            kv[:, off:off + m] = np.floor(x) if k.kind == "integer" else x
    return kv


def _spd6(rng, n, lo, hi):
    """Symmetric positive definite 6x6 matrices (column-major = row-major), scale 10^U(lo, hi)."""
    a = rng.normal(size=(n, 6, 6))
    m = np.einsum("nij,nkj->nik", a, a) + 0.1 * np.eye(6)
    return (m * 10.0 ** rng.uniform(lo, hi, (n, 1, 1))).reshape(n, 36)


def _kf_r(rng, n):
    """Measurement variances (rad^2): (2 pi / counts)^2 / 12 for 256 to 1e5 counts."""
    return (2 * np.pi / rng.uniform(256, 1e5, (n, 2))) ** 2 / 12


def _kf_riccati_points(rng, pp, n):
    """Inputs of heli_kf_riccati where it is used: the Riccati iterates P_k (k = 0..120, from P = 0) of
    real estimator models (heli_kf_setup at random rates 20 Hz-10 kHz, noise densities, encoders)."""
    from heli_ptc.codegen.exports import build, by_name

    setup = build(by_name("heli_kf_setup"), {"cse": True}).map(n)
    ric = build(by_name("heli_kf_riccati"), {"cse": True}).map(n)
    period = 10.0 ** rng.uniform(-4, -1.3, n)
    ad, qdisc, r = (np.array(o) for o in setup(pp.T, period, 10.0 ** rng.uniform(-10, -2, n),
                                               10.0 ** rng.uniform(-8, 0, n), np.floor(rng.uniform(512, 1e5, n)),
                                               np.floor(rng.uniform(512, 1e5, n))))
    k_at = rng.integers(0, 121, n)
    p = np.zeros((36, n))
    p_at = np.zeros((36, n))
    for k in range(121):
        p_at[:, k_at == k] = p[:, k_at == k]
        p = np.array(ric(p, ad, qdisc, r)[0])
    return {"p": p_at.T, "ad": ad.T, "qdisc": qdisc.T, "r": r.T}


_POINTS: dict[tuple[str, int, int], list[np.ndarray]] = {}


def make_points(name, n, seed=SEED):
    """Inputs of export ``name``: one (n, size) array per input port (generated by port name).

    Deterministic in (name, n, seed), so made once per process (some, like heli_kf_riccati's Riccati iterates,
    take seconds) and handed out as copies."""
    key = (name, n, seed)
    if key not in _POINTS:
        _POINTS[key] = _make_points(name, n, seed)
    return [a.copy() for a in _POINTS[key]]


def _make_points(name, n, seed):
    from heli_ptc.models.sampled import velfilt_coefficients

    export = next(e for e in EXPORTS if e.name == name)
    rng = np.random.default_rng([seed, sum(map(ord, name))])
    pc, pp = _pc(rng, n), _pp(rng, n)
    z, est = _z(rng, n), _est(rng, n)
    period = 10.0 ** rng.uniform(-4, -2, n)
    wc = rng.uniform(20.0, 300.0, n)
    zeta = rng.uniform(0.5, 1.2, n)
    gen = {
        "t": lambda: _times(rng, pc),
        "dt": lambda: 10.0 ** rng.uniform(-5, -2, n),
        "h": lambda: 10.0 ** rng.uniform(-6, -2, n),  # a RODAS5P step, an estimator sub-step
        "f0": lambda: rng.uniform(-50, 50, (n, signals.X.size)),
        "f_t": lambda: rng.uniform(-50, 50, (n, signals.X.size)),  # heli_cl_rodas5p: replaced below
        "jac": lambda: rng.uniform(-50, 50, (n, NJAC)),
        "mode": lambda: rng.integers(-1, 2, (n, signals.V.size)).astype(float),  # the clip's branch per channel
        "T": lambda: period,
        "period": lambda: period,
        "z": lambda: z,
        "est": lambda: est,
        "x": lambda: np.column_stack([z, est]),
        "s": lambda: np.column_stack([z, est, rng.uniform(-50, 50, (n, signals.S.size - signals.X.size))]),
        "wc": lambda: wc,
        "zeta": lambda: zeta,
        "kv": lambda: _kv(rng, n),
        "fc": lambda: np.column_stack(velfilt_coefficients(wc, zeta, period)),
        "sensing": lambda: rng.integers(0, 2, n),
        "pc": lambda: pc,
        "pp": lambda: pp,
        "pp_true": lambda: pp,  # the exact model; a differing plant: tests/test_param_files.py
        "refp": lambda: _refp(rng, n),
        "v": lambda: rng.uniform(-40, 40, (n, 2)),
        "r": lambda: (_kf_r(rng, n) if name.startswith("heli_kf") else np.column_stack(
            [rng.uniform(-1, 1, n), rng.uniform(-3, 3, n), rng.uniform(-10, 10, n),
             rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-10, 10, n)])),
        # the estimator (models/estimator.py)
        "q_acc": lambda: 10.0 ** rng.uniform(-10, 0, n),
        "q_dist": lambda: 10.0 ** rng.uniform(-8, 2, n),
        "counts_p": lambda: np.floor(rng.uniform(256, 1e5, n)),
        "counts_y": lambda: np.floor(rng.uniform(256, 1e5, n)),
        "p": lambda: _spd6(rng, n, -9, -2),
        "qdisc": lambda: _spd6(rng, n, -14, -4),
        "ad": lambda: (np.eye(6)[None] + 1e-2 * rng.normal(size=(n, 6, 6))).transpose(0, 2, 1).reshape(n, 36),
        "xh": lambda: np.column_stack([z, rng.uniform(-50, 50, (n, 2))]),
        "y": lambda: np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-7, 7, n)]),
        "l": lambda: rng.uniform(-2, 2, (n, signals.KL.size)) * 10.0 ** rng.uniform(-3, 1, (n, 1)),
        # the sampled loop with the estimator (models/sampled.py step_kalman): [z, est, prior], every sub-step count
        "sk": lambda: np.column_stack([z, est, z + 1e-2 * rng.normal(size=z.shape), rng.uniform(-50, 50, (n, 2))]),
        "substeps": lambda: rng.integers(1, 5, n),
        # the delayed maps (models/sampled.py step_delayed, step_kalman_delayed): the held volts last, beyond the
        # clip too (what a map may carry is the clipped volts; the generated function takes any)
        "sd": lambda: np.column_stack([z, est, rng.uniform(-50, 50, (n, signals.S.size - signals.X.size)),
                                       rng.uniform(-30, 30, (n, signals.V.size))]),
        "skd": lambda: np.column_stack([z, est, z + 1e-2 * rng.normal(size=z.shape), rng.uniform(-50, 50, (n, 2)),
                                        rng.uniform(-30, 30, (n, signals.V.size))]),
        # the innovation stop's model-error allowance (models/estimator.py mismatch_step)
        "w": lambda: rng.normal(size=(n, signals.XH.size)) * 10.0 ** rng.uniform(-6, 0, (n, 1)),
        "v_prev": lambda: rng.uniform(-40, 40, (n, 2)),
        "bacc": lambda: rng.uniform(-3, 3, (n, 4)),
    }
    if name == "heli_kf_riccati":
        kfp = _kf_riccati_points(rng, pp, n)
        gen.update({k: (lambda v=v: v) for k, v in kfp.items()})
    missing = [p.name for p in export.inputs if p.name not in gen]
    assert not missing, f"{name}: no point generator for input port(s) {missing}: extend make_points"
    out = []
    for p in export.inputs:
        a = np.asarray(gen[p.name](), dtype=float).reshape(n, -1)
        assert a.shape == (n, p.size), (name, p.name, a.shape)
        out.append(a)
    if name == "heli_cl_rodas5p":
        # the branch a step starts in is the clip's own at (t, x) (harness/src/simulate.c); a passing branch far
        # outside the limit would apply unbounded volts. A fifth of the saturated points hold the opposite branch.
        from heli_ptc.codegen.exports import build, by_name

        d = dict(zip([p.name for p in export.inputs], out, strict=True))
        clip = build(by_name("heli_cl_clip"), {"cse": True}).map(n)
        args = (d["refp"].T, d["pc"].T, d["pp"].T, d["pp_true"].T)
        own = np.array(clip(d["t"].T, d["x"].T, d["mode"].T, *args)[2]).T
        held = rng.random(n) < 0.2
        d["mode"][:] = np.where(held[:, None] & (own != 0.0), -own, own)
        # and f0, J, df/dt in that branch, as the driver passes them (heli_cl_rodas5p_start, or the previous
        # step's end: the same values, tests/test_rodas_fused.py); a random f0 with a passing branch can drive a
        # stage to unbounded volts
        start = build(by_name("heli_cl_rodas5p_start"), {"cse": True}).map(n)
        f0, jac, f_t = (np.array(o).T for o in start(d["t"].T, d["x"].T, d["mode"].T, *args)[:3])
        d["f0"][:], d["jac"][:], d["f_t"][:] = f0, jac, f_t
        # where the step is non-finite the driver retries with h / 4: so do the points (2 of 10,000 here)
        step = build(export, {"cse": True}).map(n)
        for _ in range(8):
            bad = ~np.all([np.all(np.isfinite(np.array(o)), axis=0) for o in step(*[a.T for a in out])], axis=0)
            if not bad.any():
                break
            d["h"][bad] *= 0.25
    return out


def eval_c(fn, inputs):
    n = inputs[0].shape[0]
    outs = [np.empty((n, p.size)) for p in fn.export.outputs]
    for i in range(n):
        res = fn(*[a[i] for a in inputs])
        for k, r in enumerate(res):
            outs[k][i] = r
    return outs


def eval_casadi(f, inputs):
    n = inputs[0].shape[0]
    res = f.map(n)(*[a.T for a in inputs])
    if not isinstance(res, (list, tuple)):
        res = [res]
    return [np.array(r.full()).T.reshape(n, -1) for r in res]


_CACHE = {}


def _c_outputs(clib, name):
    if name not in _CACHE:
        inputs = make_points(name, N_POINTS)
        _CACHE[name] = (inputs, eval_c(getattr(clib, name), inputs))
    return _CACHE[name]


@pytest.mark.parametrize("name", [e.name for e in EXPORTS])
def test_points_cover_the_edge_cases(name):
    inputs = make_points(name, N_POINTS)
    ports = [p.name for p in next(e for e in EXPORTS if e.name == name).inputs]
    d = dict(zip(ports, inputs, strict=True))
    if "pc" in d:
        pc, t = d["pc"], d["t"][:, 0]
        tp, ts = pc[:, PC.index("tp")], pc[:, PC.index("ts")]
        assert np.all(ts < tp)
        assert np.any(t == ts) and np.any(t == tp) and np.any(t >= 1000 * tp) and np.any(t == 0)
        assert set(np.unique(pc[:, PC.index("psi_kind")])) == {0, 1, 2}
        assert set(np.unique(pc[:, PC.index("input_path")])) == {0, 1, 2}
    if "pp" in d:
        pp = d["pp"]
        assert set(np.unique(pp[:, PP.index("yaw_inertia")])) == {0, 1}
        assert set(np.unique(pp[:, PP.index("K_pp")])) == {0.204, 0.072}
    for k in ("est", "x"):
        if k in d:
            assert np.all(d[k][:, -2:] > 0)
    if "substeps" in d:  # every sub-step count the map masks (models/estimator.py MAX_SUBSTEPS)
        from heli_ptc.models.estimator import MAX_SUBSTEPS

        assert set(np.unique(d["substeps"])) == set(range(1, MAX_SUBSTEPS + 1))


@pytest.mark.parametrize("name", [e.name for e in EXPORTS])
def test_c_equals_casadi_bit_for_bit(name, clib, cfuncs):
    inputs, c_out = _c_outputs(clib, name)
    ca_out = eval_casadi(cfuncs[name], inputs)
    assert len(c_out) == len(ca_out)
    for port, c, ref in zip(clib.functions[name].export.outputs, c_out, ca_out, strict=True):
        assert c.shape == ref.shape == (N_POINTS, port.size)
        assert np.all(np.isfinite(c)), f"{name}.{port.name}: non-finite C output"
        assert np.all(np.isfinite(ref)), f"{name}.{port.name}: non-finite CasADi output"
        same = c.view(np.uint64) == ref.view(np.uint64)
        if not same.all():
            i, j = np.argwhere(~same)[0]
            pytest.fail(f"{name}.{port.name}[{j}] differs at {int((~same).sum())} entries, "
                        f"first at point {i}: C {c[i, j]!r} vs CasADi {ref[i, j]!r}")


def test_saturation_is_exercised(clib):
    """The controller points really reach saturated constraints and the clip."""
    inputs, (u, hu, v_cmd, v, _est_dot, diag) = _c_outputs(clib, "heli_ctrl_step")
    pc = inputs[4]
    s1, q1 = diag[:, signals.DIAG.index("sigma1")], pc[:, PC.index("q1")]
    qp = pc[:, PC.index("qp")]
    assert np.mean(np.abs(s1) > 10 * q1) > 0.2
    assert np.mean(np.abs(s1) < q1) > 0.05
    assert np.mean(np.abs(u[:, 0]) > 10 * qp) > 0.2
    assert np.mean(np.abs(v_cmd[:, 0]) > inputs[5][:, PP.index("V_max_p")]) > 0.05
    assert np.mean(v_cmd[:, 0] != v[:, 0]) > 0.05


# --- 50 digits ------------------------------------------------------------------------------

#: Magnitude floor of the ulp metric, per point and output slot: the error is
#: |c - exact| / ulp(max(|exact|, floor)) with
#: floor = max(median over the sampled points of |exact| in that slot,
#:             sum_i |x_i d f/d x_i|)   (the input condition: the change of the
#: output when every input moves by one relative unit; a correctly rounded
#: input alone already costs floor * eps/2). The second term is what makes sin of
#: t = 1000 t_p meaningful: the C forms 2 pi f t in double like any evaluator must.
#: The diag slots h1_dot, h2_dot also get floor >= |d sigma_i/dt| =
#: gamma (|psi_dot x| + |psi (z_vel - zd_dot)|): h_dot = (1 - tanh^2(sigma/q)) dsigma/dt,
#: and once tanh rounds to 1 the factor is 0 in double while it is 4 exp(-2|sigma|/q)
#: exactly, an absolute error of a fraction of eps |dsigma/dt| (ubar_p/ubar_y add
#: h_dot to terms of that size, so they are unaffected).


def condition_floor(f, inputs):
    """sum_i |x_i| |d f_j / d x_i| per point and output slot (CasADi jacobian, doubles)."""
    import casadi as ca

    xs = [ca.SX.sym(f"a{k}", f.size1_in(k)) for k in range(f.n_in())]
    outs = f(*xs)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    flat_in = ca.vertcat(*xs)
    terms = [ca.mtimes(ca.fabs(ca.jacobian(o, flat_in)), ca.fabs(flat_in)) for o in outs]
    g = ca.Function("cond", xs, terms)
    return eval_casadi(g, inputs)


#: Bounds asserted, in ulps of the metric above (max over the 50-digit points).
#: Measured at the default seed (and seeds 1-3): reference 0.87, ctrl_step 2.6
#: (diag; u 1.3, est_dot 1.4), plant_rhs 0.84, plant_rk4 0.55, cl_rhs 1.5,
#: cl_rk4 2.3, sampled_step 2.3, sampled_jac 1.9 (ulps of each Jacobian row's largest entry;
#: reference by 50-digit central differences, tools/mpref.py); the estimator (models/estimator.py):
#: kf_setup (a fixed scaling-and-squaring exponential, 3 squarings: each doubles the rounding error)
#: see the measured value printed by the test, kf_riccati 1.6 (l; delta in ulps of 1), kf_correct, kf_predict,
#: kf_input_gain 0.21, kf_mismatch 1.2 (the innovation stop's allowance). No 50-digit reference for the
#: sampled loop with the estimator (heli_sampled_kf_step/_jac): only the bit-for-bit test covers them.
ULP_BOUND = {
    "heli_reference": 2,
    "heli_ctrl_step": 4,
    "heli_plant_rhs": 2,
    "heli_plant_rk4": 2,
    "heli_cl_rhs": 4,
    "heli_cl_rk4": 4,
    "heli_cl_clip": 4,
    "heli_cl_rodas5p": 32,
    "heli_cl_rodas5p_start": 4,
    "heli_sampled_step": 4,
    "heli_sampled_jac": 4,
    "heli_psi": 4,
    "heli_velfilt_coeffs": 4,
    "heli_scenario_vectors": 2,
    "heli_kf_setup": 8,
    "heli_kf_riccati": 4,
    "heli_kf_correct": 2,
    "heli_kf_predict": 2,
    "heli_kf_input_gain": 2,
    "heli_kf_mismatch": 4,
}

#: Per-output bounds where an output is a combination of the stages with large coefficients (RODAS5P's
#: error estimate, the last stage, and its dense-output vectors: coefficients up to 112, so their own
#: cancellation, not seen by the input-sensitivity floor; measured at the default seed: err 242,
#: dense0 9.4, dense1 715, dense2 341). A wrong coefficient or stage would be off by ~1e13 ulps.
#: The Jacobians and df/dt of the RODAS5P exports (in ulps of their row's largest derivative, see
#: _DERIVATIVE_PORTS) get the same 2048: measured at the default seed and seeds 1, 2: rodas5p jac_next 21, 150,
#: 302, f_t_next 14, 2.5, 14; rodas5p_start jac 51, 195, 106, f_t 42, 79, 54 (the AD's own cancellation, beyond
#: the row's largest entry). A wrong entry or a wrong order of the nonzeros is off by about 1e13 ulps.
ULP_BOUND_PORT = {"heli_cl_rodas5p": {"err": 2048, "dense0": 2048, "dense1": 2048, "dense2": 2048,
                                      "jac_next": 2048, "f_t_next": 2048},
                  "heli_cl_rodas5p_start": {"jac": 2048, "f_t": 2048}}

#: Fewer 50-digit points where the reference is slow (lazy numeric SymPy, ~0.2 s a point; the
#: Jacobian takes 16 of those).
N_MP_BY = {"heli_cl_rodas5p": 40, "heli_cl_rodas5p_start": 40, "heli_sampled_step": 40,
            "heli_sampled_jac": 6, "heli_kf_setup": 20, "heli_kf_riccati": 200}


#: The Jacobian outputs of the RODAS5P exports (CasADi's AD; reference by 50-digit central differences,
#: tools/mpref.py) and the df/dt output of the same point. Like heli_sampled_jac's, they are measured in ulps of
#: their row's largest derivative, max(max_j |J_ij|, |df_i/dt|): AD sums products whose cancellation an entry's
#: own magnitude or input sensitivity does not see (measured at the default seed: see the printed values).
_DERIVATIVE_PORTS = {"jac": "f_t", "jac_next": "f_t_next"}


def _derivative_row_floor(outputs, exact):
    """Per output port: the row-scale floor of the derivative ports (shape (N, size)), None for the others."""
    from heli_ptc.models.rosenbrock import closed_loop_jac_pattern

    rows = np.array(closed_loop_jac_pattern().get_triplet()[0])
    ex = {p.name: np.abs(e.astype(float)) for p, e in zip(outputs, exact, strict=True)}
    layout = {p.name: p.layout for p in outputs}
    floors = {}
    for jac, f_t in _DERIVATIVE_PORTS.items():
        if layout.get(jac) == JAC_LAYOUT:  # the RODAS5P exports' J nonzeros (not heli_sampled_jac's 8x8)
            scale = ex[f_t].copy()  # (N, 11)
            for i in range(scale.shape[1]):
                scale[:, i] = np.maximum(scale[:, i], ex[jac][:, rows == i].max(axis=1, initial=0.0))
            floors[jac], floors[f_t] = scale[:, rows], scale
    return [floors.get(p.name) for p in outputs]


def _sigma_dot_floor(inputs, diag):
    """Floor of the ctrl_step diag slots: |dsigma/dt| in h1_dot, h2_dot, 0 elsewhere; shape (N, 14)."""
    _t, z, r, _est, pc, _pp = inputs
    D = signals.DIAG
    psi, psi_dot = diag[:, D.index("psi_t")], diag[:, D.index("psi_t_dot")]
    out = np.zeros_like(diag)
    Z, R = signals.Z, signals.REF
    for slot, g, x, vel, ref_dot in (("h1_dot", "gamma1", "x1", z[:, Z.index("theta_dot")], r[:, R.index("zd1_dot")]),
                                     ("h2_dot", "gamma3", "x3", z[:, Z.index("psi_dot")], r[:, R.index("zd3_dot")])):
        out[:, D.index(slot)] = pc[:, PC.index(g)] * (
            np.abs(psi_dot * diag[:, D.index(x)]) + np.abs(psi * (vel - ref_dot)))
    return out


@pytest.fixture(scope="module")
def mpref():
    from heli_ptc.tools.mpref import MpReference

    return MpReference()


@pytest.mark.parametrize("name", [e.name for e in EXPORTS])
def test_c_vs_50_digits(name, clib, cfuncs, mpref, record_property):
    """C vs 50-digit SymPy/mpmath on the first N_MP points, error in ulps (see ULP_BOUND)."""
    from heli_ptc.tools.mpref import ulp_error

    if name not in ULP_BOUND:
        pytest.skip(f"{name}: no 50-digit reference yet (tools/mpref.py): only the bit-for-bit test covers it")
    n_mp = min(N_MP, N_MP_BY.get(name, N_MP))
    inputs, c_out = _c_outputs(clib, name)
    sub = [a[:n_mp] for a in inputs]
    exact = mpref.evaluate_many(name, sub)
    if name == "heli_sampled_jac":
        # the Jacobian's own input sensitivity would need third derivatives: use the magnitude of each
        # row of the 8x8 Jacobian (column-major) as the scale of its entries instead
        ex = exact[0].astype(float).reshape(-1, 8, 8)  # [point, column, row]
        row_scale = np.max(np.abs(ex), axis=1, keepdims=True)  # over columns -> [point, 1, row]
        cond = [np.broadcast_to(row_scale, ex.shape).reshape(-1, 64)]
    else:
        cond = condition_floor(cfuncs[name], sub)
    worst = {}
    outputs = clib.functions[name].export.outputs
    for port, c, ex, cf, rf in zip(outputs, c_out, exact, cond, _derivative_row_floor(outputs, exact), strict=True):
        floor = np.maximum(np.median(np.abs(ex.astype(float)), axis=0), cf)
        if rf is not None:
            floor = np.maximum(floor, rf)
        if name == "heli_ctrl_step" and port.name == "diag":
            floor = np.maximum(floor, _sigma_dot_floor(sub, ex.astype(float)))
        if name == "heli_kf_riccati" and port.name == "delta":
            # the change of P in standard deviations, a difference of nearly equal iterates near convergence:
            # its scale is 1 (it is compared with GAIN_TOL = 1e-12, 4500 ulps of 1)
            floor = np.maximum(floor, 1.0)
        err = ulp_error(c[:n_mp], ex, floor)
        worst[port.name] = float(err.max())
    bound = {port: ULP_BOUND_PORT.get(name, {}).get(port, ULP_BOUND[name]) for port in worst}
    record_property("max_ulps", worst)
    print(f"\n{name}: max ulps by output {worst}")
    assert all(worst[port] <= bound[port] for port in worst), f"{name}: {worst} (bounds {bound})"
