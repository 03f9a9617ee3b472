"""The Python references: CasADi RK4 iteration equals the generated C; stiff solver agrees with RK4."""

from __future__ import annotations

import numpy as np
import pytest
from heli_ptc.models import scenario, signals
from heli_ptc.tools import reference as R


def _c_iterate(clib, vec, n):
    x = np.array(vec.x0, dtype=float)
    out = [x]
    for k in range(n):
        (x,) = clib.heli_cl_rk4(k * vec.dt, vec.dt, x, vec.refp, vec.pc, vec.pp, vec.pp_true)
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("overrides", [
    {},
    {"timing.ts": 0.05},                                    # crosses the freeze inside the horizon
    {"plant.parameter_set": "seed-table"},                  # the amplifier clip is active
    {"estimates.phi0": "nominal", "input_path": "tanh_volts"},
])
def test_casadi_trajectory_bit_identical_to_c(root, clib, overrides):
    vec = scenario.load_vectors(root / "scenarios" / "paper.json", overrides)
    n = 1500
    ref = R.casadi_trajectory(vec, n, chunk=700)           # chunks must not change the result
    c = _c_iterate(clib, vec, n)
    assert ref.shape == (n + 1, signals.X.size)
    assert np.array_equal(ref, c), f"max |diff| = {np.max(np.abs(ref - c))}"


def test_chunk_size_irrelevant(paper):
    a = R.casadi_trajectory(paper, 300, chunk=300)
    b = R.casadi_trajectory(paper, 300, chunk=37)
    assert np.array_equal(a, b)


def test_stiff_agrees_with_rk4_short_horizon(root):
    # 0.1 ms RK4 vs Radau at rtol 1e-10: RK4's global error on the first second
    # is ~1e-10 (measured: about 8 digits); stated tolerance 1e-8 absolute in SI units.
    vec = scenario.load_vectors(root / "scenarios" / "paper.json", {"sim.t_end": 1.0})
    t_eval = np.linspace(0.0, 1.0, 11)
    s = R.stiff_trajectory(vec, t_eval)
    x = R.casadi_trajectory(vec)
    k = np.round(t_eval / vec.dt).astype(int)
    err = np.max(np.abs(s.x - x[k]))
    assert np.all(np.isfinite(s.x))
    assert err < 1e-8, err


def test_stiff_restarts_at_clip_crossings(root):
    # seed-table parameters saturate the pitch amplifier: the reference restarts there.
    vec = scenario.load_vectors(root / "scenarios" / "paper.json",
                                {"plant.parameter_set": "seed-table", "sim.t_end": 0.5})
    t_eval = np.linspace(0.0, 0.5, 6)
    s = R.stiff_trajectory(vec, t_eval, rtol=1e-9, atol=1e-11)
    x = R.casadi_trajectory(vec)
    k = np.round(t_eval / vec.dt).astype(int)
    assert s.n_restarts >= 1
    assert np.max(np.abs(s.x - x[k])) < 1e-7


def test_diagnostics_match_c_ctrl_step(clib, paper):
    x = R.casadi_trajectory(paper, 200)
    t = np.arange(201) * paper.dt
    rows = R.diagnostics(paper, t, x)
    assert rows.shape == (201, len(signals.CSV_COLUMNS))
    c = R.COL
    for k in (0, 57, 200):
        (r,) = clib.heli_reference(t[k], paper.refp)
        nz = signals.Z.size
        u, hu, v_cmd, v, _ed, diag = clib.heli_ctrl_step(t[k], x[k, :nz], r, x[k, nz:], paper.pc, paper.pp)
        assert rows[k, c["t"]] == t[k]
        zd1, zd3 = signals.REF.pick(r, "zd1", "zd3")
        assert rows[k, c["theta_ref"]] == zd1 and rows[k, c["psi_ref"]] == zd3
        assert np.array_equal(rows[k, c["x1"]:c["x1"] + signals.DIAG.size], diag)
        assert np.array_equal(rows[k, [c["u_p"], c["u_y"]]], u)
        assert np.array_equal(rows[k, [c["hu_p"], c["hu_y"]]], hu)
        assert np.array_equal(rows[k, [c["V_cmd_p"], c["V_cmd_y"]]], v_cmd)
        assert np.array_equal(rows[k, [c["V_p"], c["V_y"]]], v)
        assert np.array_equal(rows[k, [c[n] for n in signals.EST.names]], x[k, nz:])


def test_csv_round_trip(tmp_path, paper):
    rows = R.reference_rows(paper, decimate=7, n_steps=50)
    assert rows.shape[0] == len(range(0, 51, 7)) + 1  # plus the last step
    p = R.write_csv(tmp_path / "a.csv", rows)
    back = R.read_csv(p)
    assert np.array_equal(rows, back)
    (tmp_path / "bad.csv").write_text("t,x\n1,2\n")
    with pytest.raises(R.CsvError):
        R.read_csv(tmp_path / "bad.csv")
