"""The C scenario reader (harness/src/scenario.c) against the Python one (models/scenario.py).

* On the paper scenario the C vectors are bit-identical to ``heli_default_*``
  (what Python computed at generation time): ``heli_test_scenario``.
* On variants (other parameter set, nominal/given estimates, psi families,
  random degree values) ``heli_sim --dump-vectors`` equals
  ``scenario.load_vectors`` bit for bit.
* Bad files: both readers reject the same set, the C reader exits 2 and its
  message is Python's, word for word (tests/test_reader_agreement.py does the
  same on a generated corpus of several hundred files).
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from heli_ptc.models import scenario
from heli_ptc.tools import harness

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"


@pytest.fixture(scope="module")
def bindir() -> Path:
    return harness.build("equiv")


@pytest.fixture(scope="module")
def base() -> dict[str, Any]:
    return json.loads(PAPER.read_text())


def _dump(bindir: Path, path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(bindir / "heli_sim"), str(path), "--dump-vectors"], capture_output=True, text=True)


def _bits(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.uint64)


def _with(base: dict[str, Any], **dotted: Any) -> dict[str, Any]:
    d = copy.deepcopy(base)
    for key, val in dotted.items():
        parts = key.split("__")
        node = d
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        if val is _DELETE:
            del node[parts[-1]]
        else:
            node[parts[-1]] = val
    return d


_DELETE = object()


def test_paper_vectors_bit_identical_to_python(bindir: Path) -> None:
    r = subprocess.run([str(bindir / "heli_test_scenario"), str(PAPER)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip().endswith("ok")


def _variants(base: dict[str, Any]) -> dict[str, dict[str, Any]]:
    v: dict[str, dict[str, Any]] = {
        "paper": base,
        "seed_table": _with(base, plant__parameter_set="seed-table"),
        "phi0_nominal": _with(base, estimates__phi0="nominal"),
        "seed_phi0_nominal": _with(base, plant__parameter_set="seed-table", estimates__phi0="nominal"),
        "phi0_given": _with(base, estimates__phi0="given", estimates__phi1=[0.1, -2.5, 3e-3],
                            estimates__phi2=[7.0, 1e-7]),
        "rho_given": _with(base, estimates__rho0="given", estimates__rho=[0.123, 4.56]),
        "psi_power": _with(base, timing__psi_kind="power", timing__psi_m=3.0),
        "psi_inverse": _with(base, timing__psi_kind="inverse", timing__ts=0.0),
        "lagrangian_tanh": _with(base, plant__yaw_inertia="lagrangian", input_path="tanh_volts"),
        "u_volts_sampled": _with(base, input_path="u_volts", sim__mode="sampled", sim__decimate=5.0),
        "defaults_only": {k: v for k, v in base.items() if k not in ("input_path", "name")},
        "rig_values": _with(base, rig={"sample_rate_hz": 500.0, "theta_limit_deg": 33.3, "psi_limit_deg": 170.1,
                                       "rate_limit_deg_s": 123.4, "theta_rest_deg": -41.7, "enc_sign_p": 1.0,
                                       "udp_timeout_ms": 2.5, "backend": "udp", "lock_memory": False,
                                       "delay_samples": 1}),
    }
    rng = np.random.default_rng(20240607)
    for i in range(8):
        d = copy.deepcopy(base)
        d["initial"] = {"theta_deg": float(rng.uniform(-90, 90)), "theta_dot_deg_s": float(rng.uniform(-1000, 1000)),
                        "psi_deg": float(rng.uniform(-3600, 3600)), "psi_dot_deg_s": -0.0 if i == 0 else
                        float(rng.uniform(-1000, 1000))}
        d["reference"] = {"pitch_amp_deg": float(rng.uniform(-90, 90)), "pitch_freq_hz": float(rng.uniform(0, 50)),
                          "pitch_offset_deg": float(rng.uniform(-90, 90)),
                          "yaw_amp_deg": float(rng.uniform(-3600, 3600)), "yaw_freq_hz": float(rng.uniform(0, 50)),
                          "yaw_offset_deg": float(rng.uniform(-3600, 3600))}
        v[f"random_{i}"] = d
    return v


def test_variant_vectors_bit_identical_to_python(bindir: Path, base: dict[str, Any], tmp_path: Path) -> None:
    for name, d in _variants(base).items():
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps(d))
        py = scenario.load_vectors(p)
        r = _dump(bindir, p)
        assert r.returncode == 0, f"{name}: {r.stderr}"
        c = json.loads(r.stdout)
        for field in ("refp", "pc", "pp", "x0"):
            assert np.array_equal(_bits(c[field]), _bits(getattr(py, field))), (name, field, c[field],
                                                                                getattr(py, field))
        assert _bits(c["t_end"]) == _bits(py.t_end) and _bits(c["dt"]) == _bits(py.dt), name
        v = py.values
        assert c["sampled"] == (v["sim.mode"] == "sampled") and c["decimate"] == v["sim.decimate"], name
        rig = c["rig"]
        for ck, pk in (("theta_limit", "rig.theta_limit_deg"), ("psi_limit", "rig.psi_limit_deg"),
                       ("rate_limit", "rig.rate_limit_deg_s"), ("theta_rest", "rig.theta_rest_deg")):
            assert _bits(rig[ck]) == _bits(math.radians(v[pk])), (name, ck)
        for ck, pk in (("sample_rate_hz", "rig.sample_rate_hz"), ("enc_sign_p", "rig.enc_sign_p"),
                       ("enc_counts_y", "rig.enc_counts_y"), ("vel_wc", "rig.vel_filter_wc")):
            assert _bits(rig[ck]) == _bits(v[pk]), (name, ck)
        assert rig["udp_timeout_s"] == v["rig.udp_timeout_ms"] / 1000.0
        assert rig["backend"] == ("sim", "udp", "quanser").index(v["rig.backend"])
        assert rig["lock_memory"] == int(v["rig.lock_memory"])
        assert rig["delay_samples"] == v["rig.delay_samples"], name


def _bad_files(base: dict[str, Any]) -> dict[str, str]:
    """Invalid scenario texts by name."""
    j = json.dumps
    text = j(base, indent=1)
    bad: dict[str, str] = {
        "unknown_top": j(_with(base, bogus=1)),
        "unknown_nested": j(_with(base, gains__gamma9=1.0)),
        "missing_required": j(_with(base, timing__tp=_DELETE)),
        "missing_schema": j(_with(base, schema=_DELETE)),
        "wrong_schema": j(_with(base, schema="heli-scenario/2")),
        "string_for_number": j(_with(base, gains__gamma1="7")),
        "bool_for_number": j(_with(base, gains__gamma1=True)),
        "null_for_number": j(_with(base, bounds__q1=None)),
        "array_for_number": j(_with(base, bounds__q1=[1.0])),
        "fractional_integer": j(_with(base, sim__decimate=2.5)),
        "bool_for_bool_int": j(_with(base, sim__decimate=True)),
        "number_for_bool": j(_with(base, rig={"realtime": 1})),
        "out_of_range": j(_with(base, initial__theta_deg=95.0)),
        "open_lower_bound": j(_with(base, gains__gamma1=0.0)),
        "negative_dt": j(_with(base, sim__dt=-1e-4)),
        "dt_too_big": j(_with(base, sim__dt=0.02)),
        "ts_equals_tp": j(_with(base, timing__ts=10.0)),
        "ts_above_tp": j(_with(base, timing__ts=11.0, timing__tp=10.0)),
        "xi1_not_spd": j(_with(base, gains__xi1=[[0.1, 0, 0], [0, -0.1, 0], [0, 0, 0.1]])),
        "xi1_singular": j(_with(base, gains__xi1=[[1.0, 1.0, 0], [1.0, 1.0, 0], [0, 0, 0.1]])),
        "xi1_3x3_minor": j(_with(base, gains__xi1=[[1.0, 0.9, 0.9], [0.9, 1.0, -0.9], [0.9, -0.9, 1.0]])),
        "xi2_asymmetric": j(_with(base, gains__xi2=[[0.1, 0.01], [0.0, 0.1]])),
        "xi2_wrong_shape": j(_with(base, gains__xi2=[[0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])),
        "xi2_ragged": j(_with(base, gains__xi2=[[0.1], [0.0, 0.1]])),
        "xi2_string_element": j(_with(base, gains__xi2=[[0.1, "0"], [0.0, 0.1]])),
        "vector_short": j(_with(base, estimates__rho=[1.0])),
        "rho_zero": j(_with(base, estimates__rho0="given", estimates__rho=[0.0, 1.0])),
        "enum_unknown": j(_with(base, timing__psi_kind="exp")),
        "enum_number": j(_with(base, input_path=0)),
        "param_set_unknown": j(_with(base, plant__parameter_set="table")),
        "enc_sign_half": j(_with(base, rig={"enc_sign_p": 0.5})),
        "enc_sign_zero": j(_with(base, rig={"enc_sign_y": 0.0})),
        "delay_two_samples": j(_with(base, rig={"delay_samples": 2})),  # SAFETY: only 0 and 1 are analysed
        "delay_fraction": j(_with(base, rig={"delay_samples": 0.5})),
        "empty_section": j(_with(base, rig={})),
        "section_as_leaf": j(_with(base, gains=7.0)),
        "leaf_as_section": j(_with(base, name={"x": 1})),
        # a name given twice, or once dotted and once nested (issue 11)
        "duplicate_key": j(base).replace('"gains": {', '"gains": {"gamma1": 99.0, '),
        "duplicate_section": j(base)[:-1] + ', "bounds": {"q1": 5.0, "qp": 24.0, "q2": 8.0, "qy": 15.0}}',
        "dotted_and_nested": j(base)[:-1] + ', "timing.ts": 0.5}',
        "dotted_only": j(_with(base, timing=_DELETE, **{"timing.ts": 9.9, "timing.tp": 10.0})),
        "invalid_u_escape_in_key": text.replace('"ts": 9.9', '"ts": 9.9, "ts\\u00zz": 0.5'),
        "lone_surrogate": text.replace('"paper:', '"\\ud800paper:'),
        "huge_integer_literal": text.replace('"gamma1": 7.0', '"gamma1": ' + "1" * 5000),
        "tiny_dt": j(_with(base, sim__dt=3e-18)),
        "dt_above_t_end": j(_with(base, sim__dt=0.01, sim__t_end=0.005)),
        "too_deep": text.replace('"gamma1": 7.0', '"gamma1": ' + "[" * 100 + "]" * 100),
        "cr_line_endings": text.replace("\n", "\r").replace('"qy": 15.0', '"qy": 15.0 x'),
        "top_array": "[1, 2]",
        "top_string": '"paper"',
        "empty_file": "",
        "whitespace_only": " \n\t",
        "truncated": text[: len(text) // 2],
        "trailing_comma": text.rstrip()[:-1].rstrip() + ",}",
        "trailing_garbage": text + " x",
        "two_documents": text + text,
        "nan_literal": text.replace('"gamma1": 7.0', '"gamma1": NaN'),
        "infinity_literal": text.replace('"gamma1": 7.0', '"gamma1": Infinity'),
        "huge_number_is_inf": text.replace('"gamma1": 7.0', '"gamma1": 1e400'),
        "plus_sign": text.replace('"gamma1": 7.0', '"gamma1": +7.0'),
        "leading_zero": text.replace('"gamma1": 7.0', '"gamma1": 07.0'),
        "leading_dot": text.replace('"gamma1": 7.0', '"gamma1": .7'),
        "trailing_dot": text.replace('"gamma1": 7.0', '"gamma1": 7.'),
        "hex_number": text.replace('"gamma1": 7.0', '"gamma1": 0x7'),
        "single_quotes": text.replace('"gamma1"', "'gamma1'"),
        "comment": text.replace('"gains": {', '"gains": { /* c */'),
        "control_char_in_string": text.replace('"paper:', '"pa\x01per:'),
        "control_char_outside": text.replace('"gains": {', '"gains":\x0b{'),
        "bom": "\ufeff" + text,
        # an escaped NUL: a C string would end there (review finding)
        "nul_escape_in_enum": text.replace('"tp_over"', '"tp_over\\u0000junk"'),
        "nul_escape_in_key": text.replace('"gamma1"', '"gamma1\\u0000x"'),
        "nul_escape_in_name": text.replace('"paper:', '"pa\\u0000per:'),
    }
    return bad


def _prefix(msg: str) -> str:
    return msg.split(": ", 1)[0]


def test_bad_files_rejected_by_both_with_the_same_key(bindir: Path, base: dict[str, Any], tmp_path: Path) -> None:
    cases = {name: t.encode("utf-8") for name, t in _bad_files(base).items()}
    cases["invalid_utf8"] = json.dumps(base).replace("paper:", "pa\udcffper:").encode("utf-8", "surrogateescape")
    cases["nul_byte"] = json.dumps(base).encode() + b"\x00"
    for name, data in cases.items():
        p = tmp_path / f"{name}.json"
        p.write_bytes(data)
        with pytest.raises(scenario.ScenarioError) as ei:
            scenario.load_vectors(p)
        py_msg = str(ei.value)
        r = _dump(bindir, p)
        assert r.returncode == 2, f"{name}: C accepted or crashed (rc {r.returncode}); Python: {py_msg}"
        assert r.stdout == "", name
        c_msg = r.stderr.strip().removeprefix("heli_sim: ")
        assert "\n" not in c_msg, name
        assert c_msg == py_msg, f"{name}: C '{c_msg}' vs Python '{py_msg}'"
        # the message names the offending key (or the file for I/O and syntax errors)
        assert _prefix(c_msg) in {k.path for k in scenario.SCHEMA} | {str(p), "scenario", "gains.gamma9",
                                                                         "bogus", "rig", "gains", "bounds"}, c_msg


def test_message_texts(bindir: Path, base: dict[str, Any], tmp_path: Path) -> None:
    expect = {
        "unknown_nested": "gains.gamma9: unknown key",
        "missing_required": "timing.tp: required key is missing",
        "string_for_number": 'gains.gamma1: expected a number, got "7"',
        "bool_for_number": "gains.gamma1: expected a number, got true",
        "fractional_integer": "sim.decimate: expected an integer, got 2.5",
        "leaf_as_section": "name: expected a string, got an object",
        "section_as_leaf": "gains: expected an object, got 7.0",
        "out_of_range": "initial.theta_deg: 95.0 is out of range [-90, 90]",
        "open_lower_bound": "gains.gamma1: 0.0 is out of range (0, 1e+06]",
        "ts_equals_tp": "timing.ts: must be < timing.tp (got ts=10.0, tp=10.0)",
        "xi1_not_spd": "gains.xi1: must be positive definite",
        "xi2_asymmetric": "gains.xi2: must be symmetric",
        "enc_sign_half": "rig.enc_sign_p: must be +1 or -1",
        "empty_section": "rig: empty section",
        "huge_number_is_inf": "gains.gamma1: must be finite, got inf",
        "enum_unknown": 'timing.psi_kind: expected one of tp_over, inverse, power; got "exp"',
        "duplicate_key": "gains.gamma1: duplicate key",
        "duplicate_section": "bounds: duplicate key",
        "dotted_and_nested": "timing.ts: dotted key name (write keys nested)",
        "huge_integer_literal": "gains.gamma1: must be finite, got inf",
        "tiny_dt": "sim.dt: sim.t_end / sim.dt = 1e+19 steps, more than 1e9 (got dt=3e-18, t_end=30.0)",
        "dt_above_t_end": "sim.dt: must be <= sim.t_end (got dt=0.01, t_end=0.005)",
    }
    bad = _bad_files(base)
    for name, msg in expect.items():
        p = tmp_path / f"{name}.json"
        p.write_text(bad[name])
        r = _dump(bindir, p)
        assert r.returncode == 2
        assert r.stderr.strip() == f"heli_sim: {msg}", name
        with pytest.raises(scenario.ScenarioError) as ei:
            scenario.load_vectors(p)
        assert str(ei.value) == msg, name


def test_edge_files_accepted_by_both(bindir: Path, base: dict[str, Any], tmp_path: Path) -> None:
    text = json.dumps(base)
    cases = {
        "exponent_forms": text.replace('"gamma1": 7.0', '"gamma1": 0.7E+1').replace('"ups1": 0.02', '"ups1": 2e-2'),
        "integer_literals": text.replace('"gamma1": 7.0', '"gamma1": 7'),
        "utf8_name": text.replace("paper:", "paper \u00e9\u4e2d\U0001f681:"),
        "crlf_whitespace": json.dumps(base, indent=2).replace("\n", "\r\n"),
        # an escaped backslash followed by the text u0000 is not a NUL
        "escaped_backslash_u0000": text.replace('"paper:', '"pa\\\\u0000per:'),
        "cr_line_endings": json.dumps(base, indent=2).replace("\n", "\r"),
        "surrogate_pair_escape": text.replace('"paper:', '"\\ud83d\\ude81 paper:'),
        "escaped_key": text.replace('"gamma1"', '"\\u0067amma1"'),
        "dt_at_the_step_limit": json.dumps(_with(base, sim__dt=3e-8, sim__t_end=30.0 * (1 - 2 ** -52))),
    }
    for name, t in cases.items():
        p = tmp_path / f"{name}.json"
        p.write_bytes(t.encode("utf-8"))
        py = scenario.load_vectors(p)
        r = _dump(bindir, p)
        assert r.returncode == 0, f"{name}: {r.stderr}"
        c = json.loads(r.stdout)
        for field in ("refp", "pc", "pp", "x0"):
            assert np.array_equal(_bits(c[field]), _bits(getattr(py, field))), (name, field)


def test_missing_file_and_directory(bindir: Path, tmp_path: Path) -> None:
    for p in (tmp_path / "does-not-exist.json", tmp_path):
        with pytest.raises(scenario.ScenarioError) as ei:
            scenario.load_vectors(p)
        r = _dump(bindir, p)
        assert r.returncode == 2
        c_msg = r.stderr.strip().removeprefix("heli_sim: ")
        assert c_msg.startswith(f"{p}: cannot read: ")
        assert c_msg == str(ei.value), (c_msg, str(ei.value))


def test_number_repr_matches_python(bindir: Path) -> None:
    rng = np.random.default_rng(7)
    xs = [0.0, -0.0, 1.0, 10.0, 0.1, 1e16, 1e15, 123456789012345.6, 1e-4, 1e-5, 5e-324, 1.7976931348623157e308,
          -2.5e-7, 9.9, 1e6, 24.0]
    xs += list(rng.standard_normal(40) * 10.0 ** rng.integers(-30, 30, 40))
    r = subprocess.run([str(bindir / "heli_test_scenario"), "--repr", *(f"{x:.17g}" for x in xs)],
                       capture_output=True, text=True)
    assert r.returncode == 0
    assert r.stdout.split("\n")[:-1] == [repr(float(x)) for x in xs]
