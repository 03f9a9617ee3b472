"""The Python API (heli_ptc/api.py): scenarios, simulate, the compiled law on arrays, limit, reference.

What is proved here:

* every result equals the path it wraps: ``simulate`` continuous == ``sim_api.simulate`` bit for
  bit, and its table == the ``heli_sim`` CSV of the same scenario; sampled and rig mode == the
  ``heli_sim`` program run by hand with its own flags; ``law``/``plant_rhs``/``closed_loop_rhs``
  == the ``GeneratedLib`` functions point by point; ``limit`` (in-process) == ``heli_sim --limit``;
  ``reference("casadi")`` == the continuous RK4 run (the equivalence claim of the project);
* one shared compiled-function object, ``simulate`` and ``limit`` give, from two threads on different
  inputs, the single-threaded results bit for bit;
* every bad argument is refused before anything runs, with a message naming it;
* ``to_pandas`` and ``plot`` (headless) carry the names and units of models/signals.py;
* the README's "Python API" block runs as written, in a temporary directory.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.models import scenario as msc
from heli_ptc.models import signals

from heli_ptc import api

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"

#: A short run of the paper scenario: t_p = 2 s, t_s = 0.5 s (well inside what 1 kHz carries).
SHORT = {"sim.t_end": 1.0, "timing.tp": 2.0, "timing.ts": 0.5}


@pytest.fixture(scope="module")
def sc() -> api.Scenario:
    return api.Scenario.load(PAPER).with_(SHORT)


@pytest.fixture(scope="module")
def cont(sc):
    return api.simulate(sc, "continuous")


@pytest.fixture(scope="module")
def heli_sim():
    from heli_ptc.tools import harness

    return harness.sim_path("equiv")


def run_heli_sim(exe: Path, scenario: api.Scenario, tmp: Path, *flags: str) -> tuple[tuple[str, ...], np.ndarray]:
    """The heli_sim program run by hand: header and rows of its CSV."""
    scen = scenario.write(tmp / "s.json")
    csv = tmp / "out.csv"
    p = subprocess.run([str(exe), str(scen), "-o", str(csv), *flags], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    with csv.open() as f:
        header = tuple(f.readline().strip().split(","))
        return header, np.loadtxt(f, delimiter=",", ndmin=2)


def points(sc, n: int, seed: int):
    """n times, states and estimates around the scenario's start (a different set per seed)."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, 1.9, n)
    zs = sc.z0 + rng.normal(0.0, 0.2, (n, signals.Z.size))
    es = sc.est0 + np.abs(rng.normal(0.0, 0.1, (n, signals.EST.size)))
    return t, zs, es


def in_two_threads(work):
    """``work(0)`` and ``work(1)`` started together in two threads; their results by index."""
    got: dict[int, object] = {}
    barrier = threading.Barrier(2)

    def run(i: int) -> None:
        barrier.wait()
        got[i] = work(i)

    th = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in th:
        t.start()
    for t in th:
        t.join()
    assert set(got) == {0, 1}, "a thread failed"
    return got


# ----------------------------------------------------------------- scenario


def test_scenario_load_values_vectors_and_path(sc):
    want = msc.load_vectors(PAPER, SHORT)
    for k in ("refp", "pc", "pp", "x0"):
        np.testing.assert_array_equal(getattr(sc.vectors, k), getattr(want, k))
    assert (sc.vectors.t_end, sc.vectors.dt) == (want.t_end, want.dt)
    assert sc.path == PAPER.resolve()
    for vec, part in ((signals.Z, sc.z0), (signals.EST, sc.est0)):
        assert part.shape == (vec.size,)
        for n in vec.names:
            assert part[vec.index(n)] == want.x0[signals.X.index(n)]
    assert dict(sc.overrides) == SHORT
    assert sc.values["timing.ts"] == 0.5 and sc.values["sim.t_end"] == 1.0
    assert api.Scenario.bundled("paper").to_dict() == json.loads(PAPER.read_text())
    assert "paper" in api.Scenario.bundled_names()


def test_scenario_with_keywords_equals_dotted_and_keeps_the_original(sc):
    a = sc.with_({"gains.gamma1": 5.0})
    b = sc.with_(gains__gamma1=5.0)
    np.testing.assert_array_equal(a.vectors.pc, b.vectors.pc)
    assert a.vectors.pc[signals.PC.index("gamma1")] == 5.0
    assert sc.vectors.pc[signals.PC.index("gamma1")] == 7.0  # unchanged
    assert a.overrides["gains.gamma1"] == 5.0 and "gains.gamma1" not in sc.overrides
    np.testing.assert_array_equal(a.vectors.pc, msc.load_vectors(PAPER, {**SHORT, "gains.gamma1": 5.0}).pc)
    # numpy values are written as JSON numbers
    assert sc.with_({"reference.pitch_amp_deg": np.float32(3.0)}).values["reference.pitch_amp_deg"] == 3.0


def test_scenario_is_immutable(sc):
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.path = None  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        sc.vectors.pc[0] = 1.0
    with pytest.raises(TypeError):
        sc.overrides["x"] = 1  # type: ignore[index]
    d = sc.to_dict()
    d["timing"]["ts"] = 0.1
    assert sc.values["timing.ts"] == 0.5


def test_scenario_round_trips_through_dict_and_file(sc, tmp_path):
    again = api.Scenario.from_dict(sc.to_dict())
    assert again == sc and hash(again) == hash(sc) and sc.with_(timing__ts=0.4) != sc
    np.testing.assert_array_equal(again.vectors.pc, sc.vectors.pc)
    assert again.path is None
    back = api.Scenario.load(sc.write(tmp_path / "s.json"))
    np.testing.assert_array_equal(back.vectors.x0, sc.vectors.x0)


@pytest.mark.parametrize(("call", "exc", "msg"), [
    (lambda s: s.with_({"timing.nope": 1.0}), msc.ScenarioError, r"^timing\.nope: unknown key"),
    (lambda s: s.with_(timing__ts=-1.0), msc.ScenarioError, r"^timing\.ts: "),
    (lambda s: s.with_(timing__ts=3.0), msc.ScenarioError, r"^timing\.ts: must be < timing\.tp"),
    (lambda s: s.with_({"gains.gamma1": "big"}), msc.ScenarioError, r"^gains\.gamma1: "),
    (lambda s: s.with_({"gains.gamma1": float("nan")}), msc.ScenarioError, r"NaN"),
    (lambda s: s.with_([("timing.ts", 1.0)]), TypeError, r"^overrides: expected a dict"),
    (lambda s: s.with_({1: 2.0}), TypeError, r"^overrides: keys must be"),
    (lambda s: api.Scenario.load(3), TypeError, r"^path: expected a str or Path"),
    (lambda s: api.Scenario.load(ROOT / "no_such.json"), msc.ScenarioError, r"no_such\.json"),
    (lambda s: api.Scenario.bundled("nope"), ValueError, r"^name: expected one of .*'paper'"),
    (lambda s: api.Scenario.from_dict([]), TypeError, r"^doc: expected a dict"),
])
def test_scenario_bad_input_names_the_key(sc, call, exc, msg):
    with pytest.raises(exc, match=msg):
        call(sc)


# ----------------------------------------------------------------- simulate


def test_continuous_equals_sim_api_bit_for_bit(sc, cont):
    from heli_ptc.tools import sim_api

    r = sim_api.simulate(sc.vectors)
    assert np.array_equal(cont.t, r.t) and np.array_equal(cont.x, r.x)
    assert {k: cont.stats[k] for k in r.stats} == r.stats
    assert cont.columns == signals.CSV_COLUMNS
    assert len(cont) == 1001  # 10000 RK4 steps, every 10th row and the last


def test_continuous_rodas5p_equals_sim_api(sc):
    from heli_ptc.tools import sim_api

    res = api.simulate(sc, integrator="rodas5p", t_end=0.3, rtol=1e-6, atol=1e-8)
    r = sim_api.simulate(msc.load_vectors(PAPER, {**SHORT, "sim.t_end": 0.3}), integrator="rodas5p",
                         rtol=1e-6, atol=1e-8)
    assert np.array_equal(res.x, r.x) and res.stats["steps"] == r.stats["steps"] > 0
    assert res.scenario.values["sim.integrator"] == "rodas5p"


def test_continuous_table_is_the_heli_sim_csv(sc, cont, heli_sim, tmp_path):
    """Every column (reference, diagnostics, voltages) equals what the C simulator writes."""
    header, rows = run_heli_sim(heli_sim, sc, tmp_path, "--mode", "continuous")
    assert header == cont.columns
    assert np.array_equal(rows, cont.data)


def test_sampled_mode_is_heli_sim_sampled(sc, heli_sim, tmp_path):
    res = api.simulate(sc, "sampled", t_end=0.5, decimate=2)
    header, rows = run_heli_sim(heli_sim, sc, tmp_path, "--mode", "sampled", "--t-end", "0.5", "--decimate", "2")
    assert res.columns == header == signals.CSV_COLUMNS and np.array_equal(res.data, rows)
    period = 1.0 / sc.values["rig.sample_rate_hz"]
    np.testing.assert_allclose(res.t, np.arange(len(res)) * 2 * period, rtol=0, atol=1e-12)
    assert res.scenario.values["sim.mode"] == "sampled"


def test_rig_mode_is_heli_sim_rig_with_units_of_its_extra_columns(sc, heli_sim, tmp_path):
    res = api.simulate(sc, "rig", t_end=0.3, noise_counts=0.5, seed=7)
    header, rows = run_heli_sim(heli_sim, sc, tmp_path, "--mode", "rig", "--t-end", "0.3",
                                "--noise-counts", "0.5", "--seed", "7")
    assert res.columns == header and np.array_equal(res.data, rows)
    assert res.columns[:len(signals.CSV_COLUMNS)] == signals.CSV_COLUMNS
    assert res.units["theta_meas"] == "rad" and res.units["psi_dot_meas"] == "rad/s"
    assert not np.array_equal(res["theta_meas"], res["theta"])  # measured (noisy counts) vs true
    assert res.x.shape == (len(res), signals.X.size)


def test_rig_mode_refusal_is_a_simulation_error_with_the_reason(sc):
    with pytest.raises(api.SimulationError, match=r"refusing: timing\.ts") as e:
        api.simulate(sc.with_(timing__ts=1.9, rig__sample_rate_hz=250.0), "rig", t_end=0.1)
    assert e.value.returncode == 2


def test_simulate_runtime_failure_is_a_simulation_error(sc):
    with pytest.raises(api.SimulationError, match=r"the state became non-finite at t = 0\.0001 s"):
        api.simulate(sc, x0=np.r_[0.0, 1e300, np.zeros(9)], t_end=0.01)
    with pytest.raises(api.SimulationError, match=r"^rodas5p: more than 2 attempted steps"):
        api.simulate(sc, integrator="rodas5p", max_steps=2, t_end=0.1)


def test_simulate_from_two_threads_equals_serial(sc):
    scens = [sc.with_(timing__ts=0.4, sim__t_end=0.4), sc.with_(gains__gamma1=4.0, sim__t_end=0.4)]
    serial = [api.simulate(s) for s in scens]
    out = in_two_threads(lambda i: api.simulate(scens[i]))
    assert not np.array_equal(serial[0].data, serial[1].data)
    for i in range(2):
        assert np.array_equal(out[i].data, serial[i].data)


@pytest.mark.parametrize(("kw", "exc", "msg"), [
    ({"scenario": "scenarios/paper.json"}, TypeError, r"^scenario: expected a heli_ptc\.api\.Scenario"),
    ({"mode": "fast"}, ValueError, r"^mode: expected one of 'continuous', 'sampled', 'rig'"),
    ({"t_end": -1.0}, ValueError, r"^t_end: must be > 0"),
    ({"t_end": float("inf")}, ValueError, r"^t_end: must be finite"),
    ({"t_end": "1"}, TypeError, r"^t_end: expected a real number"),
    ({"t_end": 5000.0}, msc.ScenarioError, r"^t_end \(sim\.t_end: "),
    ({"dt": 0.5}, msc.ScenarioError, r"^dt \(sim\.dt: "),
    ({"decimate": 2.5}, TypeError, r"^decimate: expected an integer"),
    ({"decimate": 0}, ValueError, r"^decimate: must be >= 1"),
    ({"integrator": "euler"}, ValueError, r"^integrator: expected one of 'rk4', 'rodas5p'"),
    ({"rtol": 0.0}, ValueError, r"^rtol: must be > 0"),
    ({"x0": np.zeros(4)}, ValueError, r"^x0: expected shape \(11,\)"),
    ({"x0": np.full(11, np.nan)}, ValueError, r"^x0: must be finite"),
    ({"x0": np.array(["a"] * 11)}, TypeError, r"^x0: expected real numbers"),
    ({"max_steps": -1}, ValueError, r"^max_steps: must be >= 0"),
    ({"noise_counts": 1.0}, ValueError, r"^noise_counts: a rig-mode option, not for mode='continuous'"),
    ({"mode": "sampled", "seed": 3}, ValueError, r"^seed: a rig-mode option, not for mode='sampled'"),
    ({"mode": "rig", "allow_unsafe_gain": 1}, TypeError, r"^allow_unsafe_gain: expected a bool"),
    ({"mode": "sampled", "x0": np.zeros(11)}, ValueError, r"^x0: only for mode='continuous'"),
    ({"mode": "rig", "delay": 2}, ValueError, r"^delay: must be 0 or 1"),
    ({"mode": "rig", "noise_counts": -1.0}, ValueError, r"^noise_counts: must be >= 0"),
    ({"mode": "rig", "seed": 1.5}, TypeError, r"^seed: expected an integer"),
])
def test_simulate_bad_arguments_name_the_argument(sc, kw, exc, msg):
    kw = dict(kw)
    scen = kw.pop("scenario", sc)
    with pytest.raises(exc, match=msg):
        api.simulate(scen, **kw)


# -------------------------------------------------------- result objects


def test_result_signals_units_and_errors(cont):
    assert np.array_equal(cont["theta"], cont.data[:, signals.CSV_COLUMNS.index("theta")])
    assert cont.units == {c: ("s" if s == "t" else signals.CSV_SOURCES[s].entries[signals.CSV_SOURCES[s].index(k)]
                              .unit) for c, s, k in signals.CSV}
    assert (cont.units["t"], cont.units["theta"], cont.units["V_cmd_p"], cont.units["rho1"]) == \
        ("s", "rad", "V", "kg m^2")
    np.testing.assert_array_equal(cont.x[:, signals.X.index("psi")], cont["psi"])
    with pytest.raises(KeyError, match=r"signal 'thetta': not a column .*theta_ref"):
        cont["thetta"]
    with pytest.raises(ValueError, match="read-only"):
        cont["theta"][0] = 0.0


def test_to_pandas(cont):
    df = cont.to_pandas()
    assert df.index.name == "t" and list(df.columns) == list(signals.CSV_COLUMNS[1:])
    assert np.array_equal(df.index.to_numpy(), cont.t) and np.array_equal(df["V_p"].to_numpy(), cont["V_p"])
    assert df.attrs["units"]["psi_dot"] == "rad/s" and df.attrs["mode"] == "continuous"


def test_plot_headless(cont):
    fig, axes = cont.plot()
    assert len(axes) == 3 and [a.get_ylabel() for a in axes] == ["rad", "rad", "V"]
    assert [ln.get_label() for ln in axes[0].get_lines()] == ["theta", "theta_ref"]
    np.testing.assert_array_equal(axes[2].get_lines()[1].get_ydata(), cont["V_y"])
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    assert buf.getvalue()[:4] == b"\x89PNG"
    fig2, axes2 = cont.plot("u_p", ("x1", "x3"), ax=fig.subplots(2, 1))  # an array of axes, as plt.subplots
    assert fig2 is fig and axes2[1].get_ylabel() == "rad"
    with pytest.raises(KeyError, match="signal 'nope'"):
        cont.plot("nope")
    with pytest.raises(ValueError, match=r"^ax: expected 2 axes"):
        cont.plot("u_p", "u_y", ax=axes2[0])


# ------------------------------------------------------ compiled functions


def test_law_equals_generated_lib_pointwise(sc, clib):
    v = sc.vectors
    t, z, est = points(sc, 64, seed=1)
    out = api.law(t, z, v.refp, est, v.pc, v.pp)
    assert out["u"].shape == (64, 2) and out["diag"].shape == (64, 14) and out["r"].shape == (64, 6)
    for i in range(64):
        (r,) = clib.heli_reference(t[i], v.refp)
        want = clib.heli_ctrl_step(t[i], z[i], r, est[i], v.pc, v.pp)
        np.testing.assert_array_equal(out["r"][i], r)
        for name, w in zip(("u", "hu", "v_cmd", "v", "est_dot", "diag"), want, strict=True):
            assert np.array_equal(out[name][i], w), (name, i)
    one = api.law(t[-1], z[-1], v.refp, est[-1], v.pc, v.pp)
    assert one["u"].shape == (2,) and np.array_equal(one["u"], out["u"][-1])
    assert np.array_equal(out["u.u_p"], out["u"][:, 0]) and np.array_equal(out["u_y"], out.u[:, 1])
    assert np.array_equal(out["v.V_p"], out["v"][:, 0])


def test_plant_and_closed_loop_rhs_equal_generated_lib(sc, clib):
    v = sc.vectors
    t, z, est = points(sc, 16, seed=2)
    volts = np.linspace(-10, 10, 32).reshape(16, 2)
    zd = api.plant_rhs(z, volts, v.pp)["z_dot"]
    x = np.hstack([z, est])
    xd = api.closed_loop_rhs(t, x, v.refp, v.pc, v.pp).x_dot
    true = v.pp.copy()
    true[signals.PP.index("J_p")] *= 1.2  # a plant that differs from the controller's model
    xd_true = api.closed_loop_rhs(t, x, v.refp, v.pc, v.pp, pp_true=true).x_dot
    for i in range(16):
        assert np.array_equal(zd[i], clib.heli_plant_rhs(z[i], volts[i], v.pp)[0])
        assert np.array_equal(xd[i], clib.heli_cl_rhs(t[i], x[i], v.refp, v.pc, v.pp, v.pp)[0])
        assert np.array_equal(xd_true[i], clib.heli_cl_rhs(t[i], x[i], v.refp, v.pc, v.pp, true)[0])
    assert not np.array_equal(xd_true, xd)
    f = api.compiled("heli_plant_rk4")
    assert f is api.compiled("heli_plant_rk4") and f.inputs == ("dt", "z", "v", "pp")
    assert np.array_equal(f(dt=1e-3, z=z[0], v=volts[0], pp=v.pp)["z_next"],
                          clib.heli_plant_rk4(1e-3, z[0], volts[0], v.pp)[0])


def test_outputs_to_pandas(sc):
    v = sc.vectors
    t, z, est = points(sc, 5, seed=3)
    df = api.law(t, z, v.refp, est, v.pc, v.pp).to_pandas()
    assert df.shape == (5, 6 + 2 + 2 + 2 + 2 + 7 + 14)
    assert "v_cmd.V_p" in df.columns and df.attrs["units"]["u.u_p"] == "N m"


def test_one_law_object_from_two_threads_equals_single_threaded(sc):
    """The shared CompiledFunction objects, two threads, different inputs: the serial results bit for bit.

    (The ctypes wrapper before commit 14dc4c9 kept one set of input, output and work buffers per
    function object, so two threads overwrote each other's arguments; checked here through the API.)
    """
    v = sc.vectors
    sets = [points(sc, 3000, seed=10 + k) for k in range(2)]
    serial = [[api.law(t[i], z[i], v.refp, e[i], v.pc, v.pp)["v_cmd"] for i in range(len(t))] for t, z, e in sets]
    batches = [api.law(t, z, v.refp, e, v.pc, v.pp)["v_cmd"] for t, z, e in sets]

    def work(k: int):
        t, z, e = sets[k]
        pts = [api.law(t[i], z[i], v.refp, e[i], v.pc, v.pp)["v_cmd"] for i in range(len(t))]
        chunks = [api.law(t[j:j + 100], z[j:j + 100], v.refp, e[j:j + 100], v.pc, v.pp)["v_cmd"]
                  for j in range(0, len(t), 100)]
        return pts, chunks

    got = in_two_threads(work)
    for k in range(2):
        pts, chunks = got[k]
        assert all(np.array_equal(a, b) for a, b in zip(pts, serial[k], strict=True)), k
        assert np.array_equal(np.concatenate(chunks), batches[k]), k
        assert np.array_equal(batches[k], np.array(serial[k]))


@pytest.mark.parametrize(("args", "exc", "msg"), [
    ({"z": np.zeros(3)}, ValueError, r"argument 'z' must have shape \(4,\) for one point or \(n, 4\)"),
    ({"z": np.zeros((2, 2))}, ValueError, r"argument 'z' must have shape \(4,\)"),
    ({"est": [np.nan] * 7}, ValueError, r"argument 'est' must be finite, got nan at index 0"),
    ({"pc": ["a"] * 30}, TypeError, r"argument 'pc' must be real numbers"),
    ({"t": None}, TypeError, r"argument 't' must be real numbers"),
    ({"t": True}, TypeError, r"argument 't' must be real numbers"),
    ({"t": np.zeros(3), "z": np.zeros((4, 4))}, ValueError, r"argument 'z' has 4 points but argument 't' has 3"),
    ({"refp": np.zeros(5)}, ValueError, r"argument 'refp' must have shape \(6,\)"),
])
def test_law_bad_arguments_name_the_argument(sc, args, exc, msg):
    v = sc.vectors
    kw = {"t": 0.1, "z": sc.z0, "refp": v.refp, "est": sc.est0, "pc": v.pc, "pp": v.pp, **args}
    with pytest.raises(exc, match=msg):
        api.law(**kw)


def test_compiled_bad_calls(sc):
    f = api.compiled("heli_plant_rhs")
    v = sc.vectors
    with pytest.raises(ValueError, match=r"^name: expected one of .*'heli_ctrl_step'"):
        api.compiled("heli_nope")
    with pytest.raises(TypeError, match=r"missing argument\(s\) 'pp'"):
        f(sc.z0, [0.0, 0.0])
    with pytest.raises(TypeError, match=r"unknown argument 'p'"):
        f(sc.z0, [0.0, 0.0], p=v.pp)
    with pytest.raises(TypeError, match=r"argument 'z' given twice"):
        f(sc.z0, [0.0, 0.0], v.pp, z=sc.z0)
    with pytest.raises(TypeError, match=r"takes 3 arguments"):
        f(sc.z0, [0.0, 0.0], v.pp, 1.0)
    with pytest.raises(ValueError, match=r"argument 'v' must have shape \(2,\)"):
        f(sc.z0, [0.0], v.pp)
    out = f(sc.z0, [0.0, 0.0], v.pp)
    assert np.array_equal(out["z_dot.theta"], out["z_dot"][0])
    with pytest.raises(KeyError, match=r"'nope': not an output of heli_plant_rhs"):
        out["nope"]


# -------------------------------------------------------- limit, reference


def test_limit_in_process_equals_heli_sim_limit(sc, heli_sim, tmp_path):
    lim = api.limit(sc, 500.0, "ideal")
    p = subprocess.run([str(heli_sim), str(sc.write(tmp_path / "s.json")), "--limit", "--rate", "500",
                        "--sensing", "ideal"], capture_output=True, text=True, check=True)
    d = json.loads(p.stdout)
    assert lim.sensing == "ideal" and lim.period == d["T"] == 0.002
    for k in ("ts_max", "psi_max", "lyapunov_at", "rate_hz"):
        assert getattr(lim, k) == d[k], k
    assert lim.ts_unstable == (np.inf if d["ts_unstable"] is None else d["ts_unstable"])
    assert lim.runs == d["runs"] > 0 and 0.0 < lim.ts_max < sc.values["timing.tp"]
    assert set(lim.to_dict()) == {f.name for f in dataclasses.fields(lim)}


def test_limit_from_two_threads_equals_serial(sc):
    jobs = [(200.0, "filter"), (100.0, "ideal")]
    serial = [api.limit(sc, r, s) for r, s in jobs]
    got = in_two_threads(lambda i: api.limit(sc, *jobs[i]))
    strip = [{k: v for k, v in r.to_dict().items() if k != "wall_s"} for r in serial]
    assert strip[0] != strip[1]
    for i in range(2):
        assert {k: v for k, v in got[i].to_dict().items() if k != "wall_s"} == strip[i]


@pytest.mark.parametrize(("kw", "exc", "msg"), [
    ({"rate_hz": -5.0}, ValueError, r"^rate_hz: must be > 0"),
    ({"rate_hz": "fast"}, TypeError, r"^rate_hz: expected a real number"),
    ({"sensing": "perfect"}, ValueError, r"^sensing: expected one of 'filter', 'ideal'"),
    ({"rate_hz": 5.0}, msc.ScenarioError, r"^rate_hz \(rig\.sample_rate_hz: 5\.0 is out of range"),
])
def test_limit_bad_arguments(sc, kw, exc, msg):
    with pytest.raises(exc, match=msg):
        api.limit(sc, **kw)


def test_sim_api_limit_reads_the_scenario_with_the_c_reader(sc):
    """The in-process limit parses the text with the C reader: its messages, the Python reader's."""
    from heli_ptc.tools import sim_api

    bad = sc.to_dict()
    bad["timing"]["tp"] = -1.0
    with pytest.raises(msc.ScenarioError) as py:
        msc.validate(bad)
    with pytest.raises(ValueError) as c:
        sim_api.limit(json.dumps(bad))
    assert str(c.value) == str(py.value) and str(c.value).startswith("timing.tp: ")
    with pytest.raises(ValueError, match=r"^scenario: invalid JSON at line 1 column 2"):
        sim_api.limit("{")
    with pytest.raises(ValueError, match=r"^sensing: expected one of ideal, filter"):
        sim_api.limit(sc.to_json(), "none")
    with pytest.raises(TypeError, match=r"^scenario_json: expected str"):
        sim_api.limit(3)  # type: ignore[arg-type]


def test_reference_casadi_equals_continuous_c(sc):
    c = api.simulate(sc, t_end=0.2)
    ref = api.reference(sc, "casadi", t_end=0.2)
    assert ref.mode == "reference:casadi" and ref.columns == c.columns
    assert np.array_equal(ref.x, c.x)  # the bit-exactness claim of the equivalence build
    np.testing.assert_allclose(ref.data, c.data, rtol=1e-12, atol=1e-12)


def test_reference_stiff_is_close_to_rk4(sc):
    c = api.simulate(sc, t_end=0.05)
    st = api.reference(sc, "stiff", t_end=0.05)
    assert np.array_equal(st.t, c.t) and st.stats["nfev"] > 0
    np.testing.assert_allclose(st.x, c.x, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match=r"^kind: expected one of 'casadi', 'stiff'"):
        api.reference(sc, "exact")


# ------------------------------------------------------- package, README


def test_import_heli_ptc_is_lazy_and_reexports_the_api():
    code = "import sys, heli_ptc; print(sorted(m for m in ('numpy', 'casadi', 'heli_ptc.api') if m in sys.modules))"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
    assert p.stdout.strip() == "[]", p.stderr
    import heli_ptc

    for name in heli_ptc._API_NAMES:
        assert getattr(heli_ptc, name) is getattr(api, name), name
        assert name in dir(heli_ptc) and name in api.__all__
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        heli_ptc.simulat  # noqa: B018


def readme_block() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, "no ```python block in the README's Python API section"
    return m.group(1)


def test_readme_python_api_block_runs(tmp_path):
    code = readme_block()
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "MPLBACKEND": "Agg"}
    env.pop("DISPLAY", None)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "tracking.png").stat().st_size > 1000
    assert re.search(r"500 Hz carries t_s <= \d\.\d{3} s", p.stdout), p.stdout
