"""Your rig's numbers (issue 15, item 1, in part): per-parameter overrides ``plant.<name>`` of the chosen set.

Both readers take them through the same generated conversion (models/scenario.py to_vectors): absent, the set's
value; given, the override, which the plant, the controller's K^-1 and the nominal initial estimates all use.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.models import params, scenario, signals
from heli_ptc.tools import harness

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"


@pytest.fixture(scope="module")
def bindir() -> Path:
    return harness.build("equiv")


def _write(tmp_path: Path, name: str, **plant: float) -> Path:
    d = json.loads(PAPER.read_text())
    d["plant"].update(plant)
    d.setdefault("estimates", {})["phi0"] = "nominal"
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps(d))
    return p


def _c(bindir: Path, p: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(bindir / "heli_sim"), str(p), "--dump-vectors"], capture_output=True, text=True)


def test_every_plant_parameter_has_an_override_key() -> None:
    for p in params.PLANT_PARAMS:
        k = scenario.SCHEMA_BY_PATH[f"plant.{p.name}"]
        assert k.optional and k.unit == p.unit and (k.lo_open if p.positive else k.lo < 0)


def test_absent_overrides_change_nothing() -> None:
    v = scenario.load_vectors(PAPER)
    vals = params.plant_values("quanser")
    for name in params.PLANT_PARAM_NAMES:
        assert v.pp[signals.PP.index(name)] == vals[name]


@pytest.mark.parametrize("over", [{"B_p": 0.93}, {"J_p": 0.05, "m_h": 1.5, "l_cm": 0.2}, {"K_pp": 0.25, "K_yp": -0.01},
                                  {"J_y": 0.05, "B_y": 0.25}])
def test_overrides_reach_plant_controller_and_estimates_alike_in_both_readers(bindir: Path, tmp_path: Path,
                                                                              over: dict[str, float]) -> None:
    p = _write(tmp_path, "over", **over)
    py = scenario.load_vectors(p)
    for name, x in over.items():
        assert py.pp[signals.PP.index(name)] == x
    # the nominal estimates follow the overridden plant (rho1 = J_p + m l^2, Phi from true_parameters)
    pp = dict(zip(signals.PP.names, py.pp, strict=True))
    rho1 = py.x0[signals.X.index("rho1")]
    assert rho1 == pp["J_p"] + pp["m_h"] * pp["l_cm"] * pp["l_cm"]
    assert py.x0[signals.X.index("phi1_0")] == pp["B_p"] / rho1
    r = _c(bindir, p)
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    for field in ("refp", "pc", "pp", "x0"):
        assert np.array_equal(np.asarray(c[field], float).view(np.uint64), getattr(py, field).view(np.uint64)), field


@pytest.mark.parametrize("over, msg", [
    ({"J_y": -1.0}, "plant.J_y: -1.0 is out of range (0, 1000]"),
    ({"B_p": 0.0}, "plant.B_p: 0.0 is out of range (0, 1000]"),
    ({"K_pp": 0.0068 * 0.0219 / 0.072}, "plant: det K = K_pp K_yy - K_py K_yp must not be 0"),
    ({"K_py": "0.1"}, "plant.K_py: expected a number"),
])
def test_bad_overrides_are_refused_alike(bindir: Path, tmp_path: Path, over: dict[str, object], msg: str) -> None:
    p = _write(tmp_path, "bad", **over)
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.load_vectors(p)
    r = _c(bindir, p)
    assert r.returncode == 2
    assert msg in str(e.value), str(e.value)
    assert r.stderr.strip().endswith(str(e.value)), (r.stderr, str(e.value))


def test_overrides_are_read_as_the_c_reader_reads_the_written_file() -> None:
    """Review finding: overrides went around the text checks (a lone surrogate passed Python, C refused the file)."""
    for ov, msg in (({"name": "\ud800"}, "Lone surrogate escape"), ({"timing.ts": float("nan")}, "NaN is not valid")):
        with pytest.raises(scenario.ScenarioError, match=msg):
            scenario.load_vectors(PAPER, ov)


def test_an_override_through_a_non_object_is_a_message(tmp_path: Path) -> None:
    d = json.loads(PAPER.read_text())
    d["timing"] = 5
    p = tmp_path / "t.json"
    p.write_text(json.dumps(d))
    with pytest.raises(scenario.ScenarioError, match=r"^timing: expected an object, got 5"):
        scenario.load_vectors(p, {"timing.ts": 1.0})


def test_a_long_name_is_cut_at_a_character_boundary(bindir: Path, tmp_path: Path) -> None:
    """Review finding: the C reader's 128-byte name cut a UTF-8 character; --dump-vectors must stay JSON."""
    d = json.loads(PAPER.read_text())
    d["name"] = "\u00e9" * 100
    p = tmp_path / "n.json"
    p.write_text(json.dumps(d, ensure_ascii=False), encoding="utf-8")
    r = _c(bindir, p)
    assert r.returncode == 0, r.stderr
    name = json.loads(r.stdout)["name"]
    assert name == "\u00e9" * len(name) and len(name) == 63
