"""Generation: deterministic, stamped, drift-checked, refuses bad input without writing."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from heli_ptc.codegen import generate as gen
from heli_ptc.models import scenario


def _tree_bytes(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def rendered():
    opts = gen.load_options()
    t0 = time.perf_counter()
    a = gen.render(opts)
    print(f"\nrender: {time.perf_counter() - t0:.2f} s")
    return opts, a


def test_generation_is_byte_identical_run_to_run(rendered, tmp_path):
    opts, (files1, man1) = rendered
    files2, man2 = gen.render(opts)
    assert files1 == files2 and man1 == man2
    gen.write(files1, man1, tmp_path / "a")
    gen.write(files2, man2, tmp_path / "b")
    ta, tb = _tree_bytes(tmp_path / "a"), _tree_bytes(tmp_path / "b")
    assert ta == tb
    assert set(ta) >= {"manifest.json", "heli_ctrl.c", "heli_ctrl.h", "heli_layout.h", "heli_params.h"}


def test_every_generated_file_has_the_banner(rendered):
    _, (files, manifest) = rendered
    digest = manifest["input_hash"]
    assert re.fullmatch(r"sha256:[0-9a-f]{64}", digest)
    for name, text in files.items():
        head = text[:600]
        assert "DO NOT EDIT" in head, name
        assert gen.GENERATOR in head, name
        assert digest not in head, name  # the input hash lives in manifest.json only (per-file hashes)


def test_manifest_records_versions_and_hash(rendered, tmp_path):
    import casadi
    import sympy

    _, (files, manifest) = rendered
    gen.write(files, manifest, tmp_path / "g")
    m = json.loads((tmp_path / "g" / "manifest.json").read_text())
    assert m["casadi"] == casadi.__version__ and m["sympy"] == sympy.__version__
    assert m["input_hash"] == manifest["input_hash"]
    assert set(m["outputs"]) == set(files)
    from heli_ptc.codegen.exports import EXPORTS

    assert {e["name"] for e in m["exports"]} == {e.name for e in EXPORTS}


# --- drift and bad input, in a temporary copy of the repository ------------------------------

@pytest.fixture(scope="module")
def synced_copy(root, tmp_path_factory):
    """A copy of what generation reads and writes, in sync (generated, then checked) whatever the checkout's state."""
    dst = tmp_path_factory.mktemp("codegen") / "repo"
    dst.mkdir()
    for d in ("heli_ptc", "models", "codegen", "scenarios", "generated"):
        shutil.copytree(root / d, dst / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(root / "pyproject.toml", dst / "pyproject.toml")
    r = _run(dst, "generate")
    assert r.returncode == 0, r.stderr
    assert _run(dst, "check").returncode == 0
    return dst


@pytest.fixture()
def repo_copy(synced_copy, tmp_path):
    """A test's own copy of :func:`synced_copy` (to edit): generated and checked once per module, not per test."""
    dst = tmp_path / "repo"
    shutil.copytree(synced_copy, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _run(cwd: Path, cmd: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(cwd))
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "heli_ptc.codegen", cmd], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=300)
    print(f"python -m heli_ptc.codegen {cmd}: exit {r.returncode} in {time.perf_counter() - t0:.2f} s")
    return r


def test_drift_detected_and_fixed_by_generate(repo_copy):
    p = repo_copy / "models" / "params.py"
    text = p.read_text()
    assert '"B_p": Param(0.800,' in text
    p.write_text(text.replace('"B_p": Param(0.800,', '"B_p": Param(0.810,', 1))
    r = _run(repo_copy, "check")
    assert r.returncode == 1
    assert gen.FIX_COMMAND in r.stderr
    assert "models/params.py" in r.stderr
    r = _run(repo_copy, "generate")
    assert r.returncode == 0, r.stderr
    assert "0.81" in (repo_copy / "generated" / "heli_default_scenario.h").read_text()
    assert _run(repo_copy, "check").returncode == 0


def test_hand_edited_or_truncated_file_detected(repo_copy):
    c = repo_copy / "generated" / "heli_ctrl.c"
    orig = c.read_bytes()
    c.write_bytes(orig.replace(b"casadi_real", b"casadi_real ", 1))
    r = _run(repo_copy, "check")
    assert r.returncode == 1 and "heli_ctrl.c" in r.stderr and gen.FIX_COMMAND in r.stderr
    c.write_bytes(orig[: len(orig) // 2])
    r = _run(repo_copy, "check")
    assert r.returncode == 1 and "heli_ctrl.c" in r.stderr
    c.write_bytes(orig)
    assert _run(repo_copy, "check").returncode == 0


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["plant"].__setitem__("parameter_set", "nonsense"), "plant.parameter_set"),
    (lambda d: d["timing"].__setitem__("tp", 0.0), "timing.tp"),
    (lambda d: d["timing"].__setitem__("tp", -3.0), "timing.tp"),
    (lambda d: d["timing"].__setitem__("ts", d["timing"]["tp"]), "timing.ts"),
    (lambda d: d["timing"].__setitem__("ts", d["timing"]["tp"] + 1.0), "timing.ts"),
    ("gamma1_huge", "gains.gamma1"),
])
def test_bad_default_scenario_exit_2_and_nothing_written(repo_copy, edit, field):
    scen = repo_copy / "scenarios" / "paper.json"
    before = _tree_bytes(repo_copy / "generated")
    if edit == "gamma1_huge":
        text = scen.read_text()
        assert '"gamma1": 7.0' in text
        scen.write_text(text.replace('"gamma1": 7.0', '"gamma1": 1e999', 1))
    else:
        d = json.loads(scen.read_text())
        edit(d)
        scen.write_text(json.dumps(d, indent=2))
    r = _run(repo_copy, "generate")
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert field in r.stderr
    assert _tree_bytes(repo_copy / "generated") == before
    assert not [p for p in repo_copy.iterdir() if p.name.startswith(".generated")]


# --- the Python scenario reader ------------------------------------------------------------------

def _paper(root):
    return json.loads((root / "scenarios" / "paper.json").read_text())


def _load(tmp_path, doc=None, text=None):
    p = tmp_path / "s.json"
    p.write_text(text if text is not None else json.dumps(doc))
    return scenario.load(p)


def test_reader_accepts_paper(root):
    v = scenario.load(root / "scenarios" / "paper.json")
    assert v["timing.tp"] == 10.0 and v["timing.ts"] == 9.9


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d["gains"].__setitem__("gamma9", 1.0), "gains.gamma9"),
    (lambda d: d.__setitem__("colour", "red"), "colour"),
    (lambda d: d["gains"].pop("gamma1"), "gains.gamma1"),
    (lambda d: d["timing"].pop("tp"), "timing.tp"),
    (lambda d: d["gains"].__setitem__("gamma2", True), "gains.gamma2"),
    (lambda d: d["bounds"].__setitem__("q1", "10"), "bounds.q1"),
    (lambda d: d["sim"].__setitem__("decimate", 2.5), "sim.decimate"),
    (lambda d: d["gains"].__setitem__("xi1", [[1, 0, 0], [0, -1, 0], [0, 0, 1]]), "gains.xi1"),
    (lambda d: d["gains"].__setitem__("xi2", [[1, 2], [2, 1]]), "gains.xi2"),
    (lambda d: d["gains"].__setitem__("xi2", [[1, 0.5], [0.4, 1]]), "gains.xi2"),
    (lambda d: d["timing"].__setitem__("psi_kind", "cubic"), "timing.psi_kind"),
])
def test_reader_rejects_and_names_the_key(root, tmp_path, mutate, key):
    d = _paper(root)
    mutate(d)
    with pytest.raises(scenario.ScenarioError) as e:
        _load(tmp_path, d)
    assert key in str(e.value)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_reader_rejects_non_finite_literals(root, tmp_path, literal):
    text = (root / "scenarios" / "paper.json").read_text().replace('"gamma1": 7.0', f'"gamma1": {literal}', 1)
    with pytest.raises(scenario.ScenarioError) as e:
        _load(tmp_path, text=text)
    assert literal.lstrip("-") in str(e.value) or "gamma1" in str(e.value)


def test_reader_rejects_overflowing_number_naming_the_key(root, tmp_path):
    text = (root / "scenarios" / "paper.json").read_text().replace('"gamma1": 7.0', '"gamma1": 1e999', 1)
    with pytest.raises(scenario.ScenarioError) as e:
        _load(tmp_path, text=text)
    assert "gamma1" in str(e.value)


MODEL_ERRORS = [
    # (file, old, new, what the one-line message must say)
    ("models/plant.py", '    tau = torques(v, pp)\n',
     '    (fy,) = _pp(pp, "F_y")\n    tau = torques(v, pp)\n',
     ["models/plant.py:", "PP: no slot named 'F_y'", "models/params.py"]),
    ("models/params.py", '"B_p": Param(0.800,', '"B_p": Param(float("nan"),',
     ["models/params.py", "B_p", "not a finite"]),
    ("models/params.py", '"J_y": Param(0.0432, "kg m^2", _QUANSER', '"J_y": Param(-0.0432, "kg m^2", _QUANSER',
     ["models/params.py", "J_y", "must be > 0"]),
    ("models/controller.py", '    ups1, ups2, q1, qp, q2, qy = (p(n) for n in',
     '    bogus = undefined_gain\n    ups1, ups2, q1, qp, q2, qy = (p(n) for n in',
     ["models/controller.py:", "NameError"]),
    ("models/signals.py", '    ("ubar_y", "rad/s^2", "u_bar_y of (5.24)"),\n)',
     '    ("ubar_y", "rad/s^2", "u_bar_y of (5.24)"),\n    ("V1", "1", "a slot the controller does not fill"),\n)',
     ["models/controller.py:", "DIAG: no value for V1"]),
    ("models/scenario.py", 'to=("PC.gamma1",)', 'to=("PC.gamma_one",)',
     ["models/scenario.py", "PC has no slot 'gamma_one'"]),
]


@pytest.mark.parametrize("case", MODEL_ERRORS, ids=[c[3][1] for c in MODEL_ERRORS])
def test_model_errors_are_one_line_messages(repo_copy, case):
    """A mistake in models/ is exit 2 with one line naming the file and what to do; nothing is written."""
    rel, old, new, want = case
    p = repo_copy / rel
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new, 1))
    before = {f.name: f.read_bytes() for f in (repo_copy / "generated").iterdir()}
    r = _run(repo_copy, "generate")
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    first = r.stderr.splitlines()[0]
    for w in want:
        assert w in first, (w, first)
    assert {f.name: f.read_bytes() for f in (repo_copy / "generated").iterdir()} == before
    env = dict(os.environ, PYTHONPATH=str(repo_copy))
    r = subprocess.run([sys.executable, "-m", "heli_ptc.codegen", "--debug", "generate"], cwd=repo_copy, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and "Traceback" in r.stderr
