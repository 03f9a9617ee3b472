"""The RODAS5P step takes f, J and df/dt at its start and returns them at its end (issue 13): continuing from
a step's end values is the same as restarting there, and the run is the one of the previous formulation.

* At points in a frozen branch and regime (the paper and the fast reference's parameters, states around
  their start, every branch of the clip), the step's f_next, jac_next, f_t_next, margin, own equal, bit for
  bit (CasADi evaluation of the exports, which the generated C equals bit for bit: tests/test_pointwise.py),
  heli_cl_rodas5p_start at (t + h, x_next); and heli_cl_rodas5p_start's f and J equal the previous
  formulation's: heli_cl_clip's dX/dt (the old restart) and CasADi's Jacobian of the closed loop at (t, x)
  (the step used to compute it at its own start).
* A whole run of simulate() (the C driver) equals a run of the previous formulation (J and df/dt evaluated
  inside every step at its start; f from heli_cl_clip at the start and at the t_s restart) driven in Python
  over the same steps: fixed steps (h0 = h_max, a tolerance no step fails), through the restart at t_s.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from heli_ptc.codegen.exports import build, by_name
from heli_ptc.codegen.generate import load_options
from heli_ptc.models import closedloop, rosenbrock, scenario, signals
from heli_ptc.models.backend import CasadiBackend

from heli_ptc import ROOT

PAPER = ROOT / "scenarios" / "paper.json"
N_POINTS = 300


@pytest.fixture(scope="module")
def fns() -> dict[str, ca.Function]:
    opts = load_options()["casadi_options"]
    return {n: build(by_name(n), opts) for n in ("heli_cl_rodas5p", "heli_cl_rodas5p_start", "heli_cl_clip")}


def _old_jacobian() -> ca.Function:
    """J and df/dt at the step's start as the step computed them before (dense, from closedloop.rhs)."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", signals.X.size)
    mode = ca.SX.sym("mode", signals.V.size)
    refp, pc = ca.SX.sym("refp", signals.REFP.size), ca.SX.sym("pc", signals.PC.size)
    pp, ppt = ca.SX.sym("pp", signals.PP.size), ca.SX.sym("pp_true", signals.PP.size)
    tt, tr = ca.SX.sym("tt"), ca.SX.sym("tr")
    rhs = ca.vertcat(*closedloop.rhs(CasadiBackend, tt, x, refp, pc, pp, ppt, t_regime=tr, mode=mode))
    inner = ca.Function("f", [tt, x, tr, mode, refp, pc, pp, ppt],
                        [ca.densify(ca.jacobian(rhs, x)), ca.jacobian(rhs, tt)])
    jac, f_t = inner(t, x, t, mode, refp, pc, pp, ppt)  # the regime of the step's start: t_regime = t
    return ca.Function("old_jac", [t, x, mode, refp, pc, pp, ppt],
                       [ca.vertcat(*rosenbrock.jac_nonzeros(jac)), ca.densify(f_t)])


def _points(fns: dict[str, ca.Function], vec: scenario.Vectors, rng: np.random.Generator,
            n: int) -> list[np.ndarray]:
    """Step inputs (columns = points) around the scenario's start, t in [0, 1.5 t_p], mode the clip's own
    (a tenth held at the opposite limit where the clip is active), not straddling t_s."""
    tp, ts = vec.pc[signals.PC.index("tp")], vec.pc[signals.PC.index("ts")]
    t = rng.uniform(0.0, 1.5 * tp, n)
    h = 10.0 ** rng.uniform(-5, -2, n)
    t = np.where((t < ts) & (t + h >= ts), ts, t)  # in one regime
    x = vec.x0[:, None] * (1.0 + 0.3 * rng.normal(size=(signals.X.size, n)))
    x[:signals.Z.size] += 0.2 * rng.normal(size=(signals.Z.size, n))
    par = [np.tile(v[:, None], n) for v in (vec.refp, vec.pc, vec.pp, vec.pp_true)]
    own = np.array(fns["heli_cl_clip"](t[None], x, np.zeros((signals.V.size, n)), *par)[2])
    held = rng.random(n) < 0.1
    mode = np.where(held[None] & (own != 0.0), -own, own)
    return [t[None], h[None], x, mode, *par]


@pytest.fixture(scope="module", params=["paper", "fast"])
def vectors(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> scenario.Vectors:
    import json

    d = json.loads(PAPER.read_text())
    if request.param == "fast":  # the bench's fast reference (tools/bench_sim.py): the clip is active
        d["reference"].update(pitch_freq_hz=0.5, yaw_freq_hz=0.5, pitch_amp_deg=30.0, yaw_amp_deg=60.0)
    p = tmp_path_factory.mktemp("fused") / "s.json"
    p.write_text(json.dumps(d))
    return scenario.load_vectors(p)


def test_step_end_values_equal_a_restart_there(fns: dict[str, ca.Function], vectors: scenario.Vectors) -> None:
    rng = np.random.default_rng(13)
    t, h, x, mode, *par = _points(fns, vectors, rng, N_POINTS)
    start = fns["heli_cl_rodas5p_start"].map(N_POINTS)
    step = fns["heli_cl_rodas5p"].map(N_POINTS)
    f0, jac, f_t, _, _ = (np.array(o) for o in start(t, x, mode, *par))
    # the previous formulation at the start: f from heli_cl_clip, J and df/dt inside the step at (t, x)
    old_jac, old_f_t = (np.array(o) for o in _old_jacobian().map(N_POINTS)(t, x, mode, *par))
    clip_f = np.array(fns["heli_cl_clip"].map(N_POINTS)(t, x, mode, *par)[0])
    for name, new, old in (("f", f0, clip_f), ("jac", jac, old_jac), ("f_t", f_t, old_f_t)):
        assert np.all(np.isfinite(new)), name
        assert np.array_equal(new.view(np.uint64), old.view(np.uint64)), (name, np.abs(new - old).max())
    out = dict(zip(fns["heli_cl_rodas5p"].name_out(), (np.array(o) for o in step(t, h, x, f0, jac, f_t, mode, *par)),
                   strict=True))
    ok = np.all(np.isfinite(out["x_next"]), axis=0)
    assert ok.mean() > 0.9, ok.mean()  # a non-finite step is retried by the driver with h / 4
    t_end = t + h  # the same double as the step's t + h
    again = dict(zip(fns["heli_cl_rodas5p_start"].name_out(),
                     (np.array(o) for o in start(t_end, out["x_next"], mode, *par)), strict=True))
    for end, restart in (("f_next", "f"), ("jac_next", "jac"), ("f_t_next", "f_t"), ("margin", "margin"),
                         ("own", "own")):
        a, b = out[end][:, ok], again[restart][:, ok]
        same = a.view(np.uint64) == b.view(np.uint64)
        assert same.all(), f"{end} != start's {restart} at {int((~same).sum())} entries: {np.abs(a - b).max()}"
    assert np.any(mode != 0.0) and np.any(mode == 0.0)  # both kinds of branch seen (fast: the clip held)


def _old_run(fns: dict[str, ca.Function], vec: scenario.Vectors, h_fix: float, n_grid: int,
             rtol: float, atol: float) -> tuple[np.ndarray, int]:
    """The previous formulation over fixed steps h_fix on the grid t_k = k h_fix, k = 0..n_grid (the driver's
    landing on t_s and on the end, its restart at t_s in the clip's own branch, its rows: a step's x_next
    where t_k is its end, its dense output inside it): the step's J and df/dt at its own start, f from
    heli_cl_clip at a (re)start, f_next otherwise. Returns the rows (n_grid + 1, 11) and the number of steps."""
    old_jac = _old_jacobian()
    step, clip = fns["heli_cl_rodas5p"], fns["heli_cl_clip"]
    par = (vec.refp, vec.pc, vec.pp, vec.pp_true)
    ts, t_final = float(vec.pc[signals.PC.index("ts")]), n_grid * h_fix

    def restart(t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        own = np.array(clip(t, x, np.zeros(signals.V.size), *par)[2]).ravel()
        return own, np.array(clip(t, x, own, *par)[0]).ravel()

    t, x = 0.0, vec.x0.copy()
    mode, f0 = restart(t, x)
    rows, k, n = [x], 1, 0
    while t < t_final:
        t_stop = ts if t < ts < t_final else t_final
        h, last = h_fix, False
        if t + 1.05 * h >= t_stop:  # harness/src/simulate.c: land on the breakpoint exactly
            h, last = t_stop - t, True
        jac, f_t = old_jac(t, x, mode, *par)
        o = {key: np.array(v).ravel()
             for key, v in zip(step.name_out(), step(t, h, x, f0, jac, f_t, mode, *par), strict=True)}
        assert o["pivot"][0] >= 1e-8 and np.all(o["margin"] >= 0.0), t  # no rejection, no switch
        assert np.array_equal(o["own"], mode), t
        w = atol + rtol * np.maximum(np.abs(x), np.abs(o["x_next"]))
        assert np.sqrt(np.mean((o["err"] / w) ** 2)) <= 1.0, t  # accepted, as in the C
        t_new = t_stop if last else t + h
        while k <= n_grid and k * h_fix <= t_new:
            th = (k * h_fix - t) / h
            acc = o["dense0"] + th * (o["dense1"] + th * o["dense2"])
            rows.append(o["x_next"] if k * h_fix == t_new else (1.0 - th) * x + th * (o["x_next"] + (1.0 - th) * acc))
            k += 1
        t, x, n = t_new, o["x_next"], n + 1
        if last and t_stop == ts and ts < t_final:
            mode, f0 = restart(t, x)
            assert 6.0 * h >= h_fix  # the C's next step is h_fix again (growth 6x, capped at h_max)
        else:
            f0 = o["f_next"]
    return np.array(rows), n


def test_run_equals_the_previous_formulation(fns: dict[str, ca.Function]) -> None:
    """simulate() rodas5p over fixed steps through t_s (t_p = 3 s) against the old formulation in Python."""
    from heli_ptc.tools import sim_api

    vec = scenario.load_vectors(PAPER)
    pc = vec.pc.copy()
    pc[signals.PC.index("tp")], pc[signals.PC.index("ts")] = 3.0, 2.9
    vec.pc = pc
    h_fix, n_grid, rtol, atol = 2e-3, 1550, 1e2, 1e2  # 0..3.1 s; every step passes the error test: steps h_fix
    ref, n = _old_run(fns, vec, h_fix, n_grid, rtol, atol)
    r = sim_api.simulate(vec, "rodas5p", t_end=n_grid * h_fix, dt=h_fix, decimate=1, rtol=rtol, atol=atol,
                         h0=h_fix, h_max=h_fix)
    st = r.stats
    assert (st["steps"], st["rejected"], st["failed"], st["events"]) == (n, 0, 0, 0), st
    # Jacobians: one at every attempt's end, and at the start and the t_s restart
    assert st["jac_evals"] == n + 2 and st["lu"] == n, st
    assert r.x.shape == ref.shape and np.array_equal(r.t, np.arange(n_grid + 1) * h_fix)
    rel = np.abs(r.x - ref).max() / np.abs(ref).max()
    print(f"\nfixed-step run through t_s: {n} steps, {len(r.t)} rows; max rel. difference {rel:.3g}")
    assert rel <= 1e-15
