"""heli sweep (issue 15, items 3 and 4): spec validation, the table, local vs Dask, reproducing a row.

A small sweep (8 runs of the paper scenario, t_end 11 s, plant mismatch and initial states varied)
runs on a local process pool and on a Dask LocalCluster of 2 worker processes; the two Parquet
tables must be equal row by row. One row is reproduced by the command the report prints.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.models import params, scenario, signals
from heli_ptc.tools import sweep

ROOT = Path(__file__).resolve().parent.parent
QUANSER = params.PARAMETER_SETS["quanser"]


def _spec(**kw) -> dict:
    d = {"format": sweep.SPEC_FORMAT, "scenario": str(ROOT / "scenarios" / "paper.json"), "runs": 8, "seed": 7,
         "set": {"sim.t_end": 11.0, "timing.tp": 10.0, "timing.ts": 9.0},
         "vary": {"true_plant.J_p": {"scale": [0.7, 1.3]}, "true_plant.K_pp": {"scale": [0.8, 1.2]},
                  "initial.theta_deg": {"uniform": [-30.0, -10.0]},
                  "reference.pitch_amp_deg": {"uniform": [5.0, 20.0]}}}
    return d | kw


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("sweep") / "small.json"
    p.write_text(json.dumps(_spec()))
    return p


@pytest.fixture(scope="module")
def local(spec_file):
    return sweep.run_sweep(sweep.load_spec(spec_file), workers=2, progress=False)


def _rows_equal(a, b) -> None:
    ra, rb = a.to_pylist(), b.to_pylist()
    assert len(ra) == len(rb)
    for x, y in zip(ra, rb, strict=True):
        assert x.keys() == y.keys()
        for k in x:
            same = x[k] == y[k] or (isinstance(x[k], float) and math.isnan(x[k]) and math.isnan(y[k]))
            assert same, (x["run"], k, x[k], y[k])


def test_table_has_inputs_seeds_and_metrics(local) -> None:
    t = local.table
    assert t.num_rows == 8 and t.column("run").to_pylist() == list(range(8))
    cols = t.column_names
    assert cols[:2] == ["run", "seed"] and set(sweep.METRICS) <= set(cols)
    assert {"in:true_plant.J_p", "in:true_plant.K_pp", "in:initial.theta_deg"} <= set(cols)
    d = t.to_pydict()
    jp = np.array(d["in:true_plant.J_p"])
    assert np.all((jp >= 0.7 * QUANSER["J_p"].value) & (jp <= 1.3 * QUANSER["J_p"].value))
    assert len(set(jp)) == 8 and len(set(d["seed"])) == 8
    assert set(d["stop_cause"]) == {"none"}
    assert all(0 < x < 5.0 for x in d["x1_max_after_deg"]) and all(v > 1.0 for v in d["peak_vp"])
    # the varied plant reaches the runs: the peaks differ from run to run
    assert len(set(np.round(d["peak_vp"], 9))) == 8


def test_controller_keeps_its_nominal_model(spec_file) -> None:
    spec = sweep.load_spec(spec_file)
    nominal = scenario.load_vectors(spec.scenario, spec.fixed)
    for inputs in sweep.samples(spec)[:3]:
        _doc, v = sweep._overrides_for(spec, inputs)
        est = slice(signals.Z.size, None)  # rho_hat(0) = 1/b of the model, whatever the plant
        assert np.array_equal(v.pp, nominal.pp) and np.array_equal(v.x0[est], nominal.x0[est])
        assert v.pp_true[signals.PP.index("J_p")] == inputs["true_plant.J_p"]


def test_samples_are_seeded(spec_file) -> None:
    spec = sweep.load_spec(spec_file)
    assert sweep.samples(spec) == sweep.samples(spec)
    other = sweep.parse_spec(_spec(seed=8), str(spec_file))
    assert sweep.samples(other) != sweep.samples(spec)
    lhs = sweep.parse_spec(_spec(sampler="lhs"), str(spec_file))
    u = np.array([s["initial.theta_deg"] for s in sweep.samples(lhs)])
    # a Latin hypercube puts one sample in each of the 8 strata of every coordinate
    assert sorted(np.floor((u + 30.0) / 20.0 * 8).astype(int).tolist()) == list(range(8))


def test_dask_local_cluster_gives_the_same_table(spec_file, local) -> None:
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        res = sweep.run_sweep(sweep.load_spec(spec_file), scheduler=client, progress=False, chunk=3)
    assert res.workers == 2
    _rows_equal(res.table, local.table)


def test_a_row_is_reproduced_by_its_command(spec_file, local, tmp_path) -> None:
    out = tmp_path / "t.parquet"
    sweep.write_table(local.table, out)
    md, png = sweep.write_report(sweep.load_spec(spec_file), local, out)
    text = md.read_text()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cmd = sweep.repro_command(str(spec_file), 5)
    assert "## The 5 worst runs" in text and "python -m heli_ptc.tools.heli sweep" in text
    import pyarrow.parquet as pq

    _rows_equal(pq.read_table(out), local.table)
    r = subprocess.run([sys.executable, "-m", *cmd.split()[2:], "--no-progress"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout.strip().splitlines()[-1])
    want = local.table.to_pylist()[5]
    assert row.keys() == want.keys()
    for k, v in want.items():
        assert row[k] == v or (isinstance(v, float) and math.isnan(v) and math.isnan(row[k])), (k, row[k], v)


def test_rig_mode_run_records_the_safe_stop_cause(tmp_path) -> None:
    spec = sweep.parse_spec({"format": sweep.SPEC_FORMAT, "scenario": str(ROOT / "scenarios" / "rig.json"),
                             "runs": 2, "seed": 1, "mode": "rig", "noise_counts": 0.5,
                             "set": {"sim.t_end": 3.0, "rig.estimator": "kalman",
                                     "estimator.innov_limit_counts": 1.0, "estimator.innov_periods": 1},
                             "vary": {"true_plant.K_pp": {"scale": [0.8, 0.9]}}}, str(tmp_path / "s.json"))
    res = sweep.run_sweep(spec, workers=1, progress=False)
    d = res.table.to_pydict()
    assert d["stop_cause"] == ["estimator_innovation"] * 2, d
    assert d["seed"][0] != d["seed"][1]


@pytest.mark.parametrize("change, want", [
    ({"format": "heli-sweep/0"}, 'format: expected "heli-sweep/1"'),
    ({"runs": 0}, "runs: 0 is out of range [1, 1e+07]"),
    ({"runs": 2.5}, "runs: expected an integer, got 2.5"),
    ({"sampler": "halton"}, 'sampler: expected one of sobol, lhs; got "halton"'),
    ({"mode": "sampled"}, "mode: expected one of continuous, rig"),
    ({"bogus": 1}, "bogus: unknown key"),
    ({"vary": {"plant.J_q": {"uniform": [0, 1]}}}, "vary.plant.J_q: not a scenario key"),
    ({"vary": {"true_plant.J_p": {"normal": [0, 1]}}}, "vary.true_plant.J_p: expected one of"),
    ({"vary": {"true_plant.J_p": {"scale": [1.2, 0.8]}}}, "vary.true_plant.J_p.scale: expected [lo, hi]"),
    ({"vary": {"initial.theta_deg": {"uniform": [-100.0, 0.0]}}},
     "vary.initial.theta_deg: initial.theta_deg: -100.0 is out of range [-90, 90]"),
    ({"vary": {"rig.estimator": {"uniform": [0, 1]}}}, "vary.rig.estimator.uniform: rig.estimator is a enum key"),
    ({"vary": {"input_path": {"choice": ["torque", "volts", "u_volts"]}}},
     'vary.input_path: input_path: expected one of torque, tanh_volts, u_volts; got "volts"'),
    ({"set": {"timing.ts": 20.0}}, "scenario: timing.ts: must be < timing.tp"),
    ({"noise_counts": 0.5}, "noise_counts: sensor noise needs mode \"rig\""),
    ({"output_dt": 0.0}, "output_dt: 0.0 is out of range (0, 10]"),
])
def test_spec_validation_names_the_key(tmp_path, change, want) -> None:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(_spec(**change)))
    with pytest.raises(sweep.SpecError) as e:
        sweep.load_spec(p)
    assert str(e.value).startswith(f"{p}: ") and want in str(e.value), str(e.value)


def test_cli_bad_spec_is_exit_2_with_one_line(tmp_path) -> None:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(_spec(runs=-1)))
    r = subprocess.run([sys.executable, "-m", "heli_ptc.tools.heli", "sweep", str(p)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        f"heli sweep: error: {p}: runs: -1 is out of range [1, 1e+07]"], r.stderr
