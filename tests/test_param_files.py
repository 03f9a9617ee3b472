"""Parameter files and the plant/controller split (issue 15, items 1 and 2).

* Both scenario readers (models/scenario.py and harness/src/scenario.c via ``heli_test_scenario
  --batch``) accept the same parameter files with bit-identical vectors and refuse the same bad
  ones with the same message.
* The file's values reach the plant vector and the controller's nominal initial estimates through
  the one conversion (equal, bit for bit, to the same values given as ``plant.<name>``); overrides
  apply on top; ``heli identify`` writes a file a scenario reads back (round trip).
* ``true_plant.<name>``: the default is bit-identical (pp_true = pp); a differing plant changes the
  plant and not the controller, pointwise on the generated functions; the C simulator and CasADi
  iterate the split closed loop bit for bit; rig mode's ``--plant-scale`` multiplies pp_true.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.models import params, scenario, signals
from heli_ptc.tools import harness

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
QUANSER = params.PARAMETER_SETS["quanser"]


@pytest.fixture(scope="module")
def bindir() -> Path:
    return harness.build("equiv", targets=["heli_test_scenario", "heli_sim"])


def _bits(x) -> list[str]:
    return [f"{u:016x}" for u in np.atleast_1d(np.asarray(x, dtype=np.float64)).view(np.uint64)]


def _python(p: Path) -> str:
    """One line as heli_test_scenario --batch prints it (tests/test_reader_agreement.py's format)."""
    try:
        v = scenario.load_vectors(p)
    except scenario.ScenarioError as e:
        return f"err {e}"
    words = ["ok"]
    for a in (v.refp, v.pc, v.pp, v.x0, v.pp_true, v.t_end, v.dt):
        words += _bits(a)
    return " ".join(words + [str(int(v.values["sim.mode"] == "sampled")), str(v.values["sim.decimate"])])


def _c(bindir: Path, paths: list[Path]) -> list[str]:
    r = subprocess.run([str(bindir / "heli_test_scenario"), "--batch"], input="".join(f"{p}\n" for p in paths),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.split("\n")[:-1]


def _good() -> dict:
    return {"format": params.PARAMETER_FILE_FORMAT, "name": "test rig",
            "parameters": {n: {"value": p.value * (1.07 if n in ("J_p", "B_y") else 1.0), "unit": p.unit,
                               "source": f"measured {n}", "std_error": 0.01 * abs(p.value)}
                           for n, p in QUANSER.items()}}


def _bad_files() -> dict[str, object]:
    """Bad parameter files (document or raw text) and the text the message must contain."""
    out: dict[str, object] = {}

    def mut(name, f, want):
        d = _good()
        f(d)
        out[name] = (d, want)

    mut("negative_inertia", lambda d: d["parameters"]["J_p"].__setitem__("value", -0.01),
        "parameters.J_p.value: -0.01 is out of range (0, 1000]")
    mut("zero_damping", lambda d: d["parameters"]["B_y"].__setitem__("value", 0.0), "parameters.B_y.value: 0.0")
    mut("k_out_of_range", lambda d: d["parameters"]["K_py"].__setitem__("value", 2000.0),
        "parameters.K_py.value: 2000.0 is out of range [-1000, 1000]")
    mut("unit", lambda d: d["parameters"]["B_p"].__setitem__("unit", "N/V"),
        'parameters.B_p.unit: expected "N m s/rad", got "N/V"')
    mut("missing", lambda d: d["parameters"].pop("m_h"), "parameters.m_h: missing")
    mut("unknown", lambda d: d["parameters"].__setitem__("J_q", dict(d["parameters"]["J_p"])),
        "parameters.J_q: unknown parameter (known: J_p, J_y,")
    mut("not_a_parameter", lambda d: d["parameters"].__setitem__("yaw_inertia", dict(d["parameters"]["J_p"])),
        "parameters.yaw_inertia: unknown parameter")
    mut("det_sign", lambda d: [d["parameters"][k].__setitem__("value", v)
                               for k, v in (("K_pp", 0.072), ("K_yy", 0.0068), ("K_py", 0.204))],
        "has the sign opposite to parameter set quanser's")
    mut("det_zero", lambda d: [d["parameters"][k].__setitem__("value", 0.0) for k in ("K_pp", "K_py")],
        "det K = K_pp K_yy - K_py K_yp must not be 0")
    mut("format", lambda d: d.__setitem__("format", "heli-parameters/2"), 'format: expected "heli-parameters/1"')
    mut("no_format", lambda d: d.pop("format"), "format: required key is missing")
    mut("top_unknown", lambda d: d.__setitem__("plant", {}), ": plant: unknown key")
    mut("entry_unknown", lambda d: d["parameters"]["g"].__setitem__("sigma", 1.0), "parameters.g.sigma: unknown key")
    mut("no_value", lambda d: d["parameters"]["g"].pop("value"), "parameters.g.value: required key is missing")
    mut("value_string", lambda d: d["parameters"]["g"].__setitem__("value", "9.81"),
        'parameters.g.value: expected a number, got "9.81"')
    mut("no_source", lambda d: d["parameters"]["l_cm"].__setitem__("source", ""), "l_cm.source: must not be empty")
    mut("std_error", lambda d: d["parameters"]["l_cm"].__setitem__("std_error", -1.0),
        "parameters.l_cm.std_error: -1.0 is out of range [0, inf]")
    mut("parameters_array", lambda d: d.__setitem__("parameters", []), "parameters: expected an object, got an array")
    out["syntax"] = ('{"format": "heli-parameters/1", "parameters": {}]', "invalid JSON at line 1 column")
    out["duplicate_member"] = ('{"format": "heli-parameters/1", "parameters": {"J_p": {"value": 1.0, "value": 2.0}}}',
                               "parameters.J_p.value: duplicate key")
    out["not_object"] = ("[1, 2]", "the top level must be a JSON object")
    return out


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> dict[str, tuple[Path, str | None]]:
    """Scenario files naming parameter files (relative, in a sub-directory, absolute), good and bad."""
    d = tmp_path_factory.mktemp("pfiles")
    (d / "sub").mkdir()
    base = json.loads(PAPER.read_text())
    out: dict[str, tuple[Path, str | None]] = {}

    def add(name, pf_text, ref, plant_extra=None, where=d):
        (where / f"{name}.params.json").write_text(pf_text)
        sc = copy.deepcopy(base)
        sc["plant"]["parameter_file"] = ref if ref is not None else str(where / f"{name}.params.json")
        sc["plant"].update(plant_extra or {})
        (d / f"{name}.json").write_text(json.dumps(sc))
        return d / f"{name}.json"

    good = json.dumps(_good(), indent=1)
    out["good"] = (add("good", good, "good.params.json"), None)
    out["good_subdir"] = (add("good_subdir", good, "sub/good_subdir.params.json", where=d / "sub"), None)
    out["good_absolute"] = (add("good_absolute", good, None), None)
    out["good_override"] = (add("good_override", good, "good_override.params.json", {"J_p": 0.05, "K_yp": 0.03}),
                            None)
    for name, (doc, want) in _bad_files().items():
        text = doc if isinstance(doc, str) else json.dumps(doc)
        out[name] = (add(name, text, f"{name}.params.json"), want)
    sc = copy.deepcopy(base)
    sc["plant"]["parameter_file"] = "no_such.params.json"
    (d / "no_file.json").write_text(json.dumps(sc))
    out["no_file"] = (d / "no_file.json", "no_such.params.json: cannot read: No such file or directory")
    return out


@pytest.fixture(scope="module")
def both(bindir, corpus) -> dict[str, tuple[str, str]]:
    names = list(corpus)
    c = _c(bindir, [corpus[n][0] for n in names])
    return {n: (_python(corpus[n][0]), c[i]) for i, n in enumerate(names)}


def test_both_readers_agree_on_good_and_bad_files(both, corpus) -> None:
    for name, (py, c) in both.items():
        assert py == c, (name, py[:300], c[:300])
        want = corpus[name][1]
        if want is None:
            assert py.startswith("ok"), (name, py)
        else:
            assert py.startswith("err plant.parameter_file: ") and want in py, (name, want, py)


def test_file_values_reach_the_plant_and_the_nominal_estimates(corpus) -> None:
    v = scenario.load_vectors(corpus["good"][0])
    pf = v.values[scenario.PARAMETER_FILE]
    assert pf.name == "test rig" and pf.values["B_p"].source == "measured B_p"
    for n in params.PLANT_PARAM_NAMES:
        assert v.pp[signals.PP.index(n)] == pf.values[n].value
    assert np.array_equal(v.pp, v.pp_true)
    # the same values as per-parameter overrides: the same conversion, bit for bit (rho_hat(0) = 1/b included)
    same = scenario.load_vectors(PAPER, {f"plant.{n}": pf.values[n].value for n in params.PLANT_PARAM_NAMES}
                                 | {"estimates.phi0": "zero"})
    assert np.array_equal(v.x0, same.x0) and np.array_equal(v.pp, same.pp)
    nominal = scenario.load_vectors(PAPER)
    est = slice(signals.Z.size, None)
    rho1 = signals.EST.index("rho1")
    assert v.x0[est][rho1] != nominal.x0[est][rho1]  # J_p + m l^2 of the file, not the set's
    # Phi_hat(0) nominal from the file too
    a = scenario.load_vectors(corpus["good"][0], {"estimates.phi0": "nominal"})
    b = scenario.load_vectors(PAPER, {"estimates.phi0": "nominal"} | {f"plant.{n}": pf.values[n].value
                                                                       for n in params.PLANT_PARAM_NAMES})
    assert np.array_equal(a.x0, b.x0) and not np.array_equal(a.x0, scenario.load_vectors(
        PAPER, {"estimates.phi0": "nominal"}).x0)


def test_overrides_apply_on_top_of_the_file(corpus) -> None:
    v = scenario.load_vectors(corpus["good_override"][0])
    assert v.pp[signals.PP.index("J_p")] == 0.05 and v.pp[signals.PP.index("K_yp")] == 0.03
    assert v.pp[signals.PP.index("B_y")] == QUANSER["B_y"].value * 1.07  # from the file
    for k in ("good_subdir", "good_absolute"):
        assert np.array_equal(scenario.load_vectors(corpus[k][0]).pp, scenario.load_vectors(corpus["good"][0]).pp)


def test_identify_writes_the_format_a_scenario_reads(bindir, tmp_path) -> None:
    """identify -> parameter file -> scenario, in both readers (a 20 s rig-realistic log)."""
    log, pfile = tmp_path / "log.csv", tmp_path / "rig.params.json"
    ident = ROOT / "scenarios" / "identify.json"
    r = subprocess.run([str(bindir / "heli_sim"), str(ident), "--mode", "rig", "--t-end", "20", "--decimate", "1",
                        "-o", str(log)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "heli_ptc.tools.heli", "identify", str(log), "--scenario", str(ident),
                        "-o", str(pfile)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads(pfile.read_text())
    assert doc["format"] == params.PARAMETER_FILE_FORMAT
    sc = json.loads(ident.read_text())
    sc["plant"]["parameter_file"] = pfile.name
    (tmp_path / "s.json").write_text(json.dumps(sc))
    py, c = _python(tmp_path / "s.json"), _c(bindir, [tmp_path / "s.json"])[0]
    assert py == c and py.startswith("ok"), (py[:300], c[:300])
    v = scenario.load_vectors(tmp_path / "s.json")
    for n in params.PLANT_PARAM_NAMES:
        assert v.pp[signals.PP.index(n)] == doc["parameters"][n]["value"]
    assert "identified from log.csv" in v.values[scenario.PARAMETER_FILE].values["B_p"].source


# ---- the plant/controller split ----------------------------------------------------------------

def test_default_plant_is_the_model_bit_for_bit() -> None:
    for name in ("paper.json", "rig.json", "identify.json"):
        v = scenario.load_vectors(ROOT / "scenarios" / name)
        assert np.array_equal(v.pp, v.pp_true), name


def test_true_plant_keys_change_the_plant_only() -> None:
    base = scenario.load_vectors(PAPER)
    v = scenario.load_vectors(PAPER, {"true_plant.J_p": 0.05, "true_plant.K_yy": 0.08})
    assert np.array_equal(v.pp, base.pp) and np.array_equal(v.x0, base.x0) and np.array_equal(v.pc, base.pc)
    diff = {signals.PP.names[i] for i in np.flatnonzero(v.pp_true != v.pp)}
    assert diff == {"J_p", "K_yy"}
    assert v.pp_true[signals.PP.index("J_p")] == 0.05


def test_split_pointwise_on_the_generated_functions(clib) -> None:
    """heli_cl_rhs(.., pp, pp_true): dz/dt is the plant at pp_true driven by the law at pp; dest/dt the law's."""
    rng = np.random.default_rng(15)
    n = 400
    v = scenario.load_vectors(PAPER)
    pp = np.tile(v.pp, (n, 1))
    ppt = pp.copy()
    for name in params.PLANT_PARAM_NAMES:
        if name != "g":
            ppt[:, signals.PP.index(name)] *= rng.uniform(0.7, 1.3, n)
    t = rng.uniform(0.0, 15.0, n)
    x = np.tile(v.x0, (n, 1)) + rng.normal(0.0, 0.2, (n, signals.X.size)) * np.r_[np.ones(4), 0.1 * np.ones(7)]
    x[:, signals.Z.size + signals.EST.index("rho1")] = np.abs(x[:, signals.Z.size + signals.EST.index("rho1")])
    x[:, signals.Z.size + signals.EST.index("rho2")] = np.abs(x[:, signals.Z.size + signals.EST.index("rho2")])
    nz = signals.Z.size
    (xd,) = clib.heli_cl_rhs(t, x, v.refp, v.pc, pp, ppt)
    (xd_same,) = clib.heli_cl_rhs(t, x, v.refp, v.pc, pp, pp)
    (r,) = clib.heli_reference(t, v.refp)
    _u, _hu, v_cmd, _v, est_dot, _d = clib.heli_ctrl_step(t, x[:, :nz], r, x[:, nz:], v.pc, pp)
    (zd_true,) = clib.heli_plant_rhs(x[:, :nz], v_cmd, ppt)
    (zd_model,) = clib.heli_plant_rhs(x[:, :nz], v_cmd, pp)
    # the controller: its estimates' derivative does not see the plant's parameters at all
    assert np.array_equal(xd[:, nz:], xd_same[:, nz:])
    np.testing.assert_allclose(xd[:, nz:], est_dot, rtol=1e-12, atol=1e-12)
    # the plant: integrated with pp_true, the law's volts computed with the model pp
    np.testing.assert_allclose(xd[:, :nz], zd_true, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(xd_same[:, :nz], zd_model, rtol=1e-12, atol=1e-12)
    assert np.mean(np.any(xd[:, :nz] != xd_same[:, :nz], axis=1)) > 0.9
    # the model pp enters the plant's input only through the law: a different model, other volts
    pp2 = pp.copy()
    pp2[:, signals.PP.index("K_pp")] *= 1.2
    (xd_m,) = clib.heli_cl_rhs(t, x, v.refp, v.pc, pp2, ppt)
    _u, _hu, v_cmd2, _v, _e, _d = clib.heli_ctrl_step(t, x[:, :nz], r, x[:, nz:], v.pc, pp2)
    (zd2,) = clib.heli_plant_rhs(x[:, :nz], v_cmd2, ppt)
    np.testing.assert_allclose(xd_m[:, :nz], zd2, rtol=1e-12, atol=1e-12)


def test_split_c_simulator_equals_casadi_bit_for_bit() -> None:
    from heli_ptc.tools import reference, sim_api

    v = scenario.load_vectors(PAPER, {"true_plant.J_p": 0.046, "true_plant.B_p": 0.7, "true_plant.K_py": 0.01,
                                      "sim.t_end": 0.2})
    n = reference.n_steps_of(v)
    cas = reference.casadi_trajectory(v, n)
    c = sim_api.simulate(v, "rk4", decimate=1)
    assert c.x.shape == cas.shape and np.array_equal(c.x, cas)
    nominal = sim_api.simulate(scenario.load_vectors(PAPER, {"sim.t_end": 0.2}), "rk4", decimate=1)
    assert not np.array_equal(nominal.x, c.x)


def test_rig_mode_plant_scale_multiplies_the_true_plant(bindir, tmp_path) -> None:
    rig = json.loads((ROOT / "scenarios" / "rig.json").read_text())
    rig["sim"]["t_end"] = 1.5
    jp = QUANSER["J_p"].value
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(rig | {"true_plant": {"J_p": jp * 1.1}}))
    b.write_text(json.dumps(rig))

    def run(p, *extra):
        out = tmp_path / (p.stem + "".join(extra).replace("=", "_") + ".csv")
        r = subprocess.run([str(bindir / "heli_sim"), str(p), "--mode", "rig", "-o", str(out), *extra],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        return out.read_text()

    scaled_in_file = run(a)
    assert scaled_in_file == run(b, "--plant-scale", "J_p=1.1")
    assert scaled_in_file != run(b)
