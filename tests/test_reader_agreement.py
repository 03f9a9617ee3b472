"""The two scenario readers agree on a generated corpus of mutated files (issue 11, items 4 and 5).

The corpus (seeded, deterministic) is made here from ``scenarios/paper.json``
and ``scenarios/rig.json``: duplicated keys, dotted/nested collisions, bad and
valid escapes, lone surrogates, overlong and huge numbers, deep nesting, CR /
CRLF line endings, UTF-8 edge cases, truncations, type changes, out-of-range
values, tiny ``sim.dt``, random byte edits, files at and over the size
limit. Every file is read by Python (``models.scenario.load_vectors``) and by
C (``heli_test_scenario --batch``, one process for the whole corpus); for each
file both must accept, with bit-identical vectors, or both reject with the
same message. ``HELI_AGREEMENT_RANDOM=N`` adds N further random byte edits
(default 250) for a longer run.
"""

from __future__ import annotations

import copy
import json
import math
import os
import random
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from heli_ptc.models import scenario
from heli_ptc.tools import harness

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
RIG = ROOT / "scenarios" / "rig.json"
SEED = 20260511
N_RANDOM = int(os.environ.get("HELI_AGREEMENT_RANDOM", "250"))
RAW = "@@RAW@@"  # placeholder string replaced by raw JSON text after json.dumps


@pytest.fixture(scope="module")
def bindir() -> Path:
    return harness.build("equiv", targets=["heli_test_scenario"])


# ---- building the corpus ---------------------------------------------------------------------

def _dump(doc: Any, rng: random.Random, raw: str | None = None) -> str:
    text = json.dumps(doc, indent=rng.choice([None, 1, 2]), ensure_ascii=rng.random() < 0.5)
    if raw is not None:
        text = text.replace(json.dumps(RAW), raw, 1)
    return text


def _leaves(doc: dict[str, Any]) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for k, v in doc.items():
        if isinstance(v, dict):
            out += [(k, k2) for k2 in v]
        else:
            out.append((k,))
    return out


def _put(doc: dict[str, Any], path: tuple[str, ...], val: Any) -> dict[str, Any]:
    d = copy.deepcopy(doc)
    node = d
    for p in path[:-1]:
        node = node.setdefault(p, {})
    node[path[-1]] = val
    return d


def _drop(doc: dict[str, Any], path: tuple[str, ...]) -> dict[str, Any]:
    d = copy.deepcopy(doc)
    node = d
    for p in path[:-1]:
        node = node[p]
    del node[path[-1]]
    return d


def _number_keys(kinds: tuple[str, ...] = ("number",)) -> list[scenario.Key]:
    return [k for k in scenario.SCHEMA if k.kind in kinds]


def _path(key: scenario.Key) -> tuple[str, ...]:
    return tuple(key.path.split("."))


def _corpus() -> dict[str, bytes]:
    rng = random.Random(SEED)
    paper_text, rig_text = PAPER.read_text(), RIG.read_text()
    paper, rig = json.loads(paper_text), json.loads(rig_text)
    bases = {"paper": paper, "rig": rig}
    out: dict[str, bytes] = {}

    def add(name: str, text: str | bytes) -> None:
        assert name not in out, name
        out[name] = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text

    def raw_at(tag: str, doc: dict[str, Any], path: tuple[str, ...], raw: str) -> None:
        add(tag, _dump(_put(doc, path, RAW), rng, raw))

    # -- the files as they are, and valid variants (bit-identical vectors)
    add("paper", paper_text)
    add("rig", rig_text)
    for b, doc in bases.items():
        add(f"{b}_compact", json.dumps(doc, separators=(",", ":")))
        add(f"{b}_crlf", json.dumps(doc, indent=2).replace("\n", "\r\n"))
        add(f"{b}_cr", json.dumps(doc, indent=2).replace("\n", "\r"))
        add(f"{b}_tabs", json.dumps(doc, indent="\t"))
    for i in range(40):
        b = rng.choice(list(bases))
        doc = copy.deepcopy(bases[b])
        for key in rng.sample([k for k in _number_keys() if not k.path.startswith("sim.")], 6):
            lo = key.lo if math.isfinite(key.lo) else -1e6
            hi = key.hi if math.isfinite(key.hi) else 1e6
            x = rng.choice([lo, hi, rng.uniform(lo, hi), math.nextafter(hi, -math.inf),
                            math.nextafter(lo, math.inf), lo + (hi - lo) * 1e-9])
            if key.lo_open and x <= key.lo:
                x = math.nextafter(key.lo, math.inf)
            doc = _put(doc, _path(key), x)
        if doc["timing"]["ts"] >= doc["timing"]["tp"]:
            doc["timing"]["ts"] = doc["timing"]["tp"] / 2
        doc["rig"] = dict(doc.get("rig", {}), enc_sign_p=rng.choice([1.0, -1.0]), enc_sign_y=rng.choice([1, -1]))
        for key in _number_keys(("enum",)):
            if rng.random() < 0.3 and key.path != "schema":
                doc = _put(doc, _path(key), rng.choice(key.choices))
        if doc["estimates"].get("phi0") == "given":
            doc["estimates"].update(phi1=[rng.uniform(-5, 5) for _ in range(3)], phi2=[0.5, -1e-3])
        add(f"valid_random_{i}", _dump(doc, rng))
    for i, name in enumerate(["p\u00e9 \u4e2d \U0001f681", "x" * 500, "tab\there", 'q"uote\\', "\u2028\u2029",
                              "\u007f\u0080", "", " " * 3]):
        add(f"valid_name_{i}", _dump(_put(paper, ("name",), name), rng))
    for i, raw in enumerate(['"\\u0070aper"', '"\\ud83d\\ude81"', '"a\\/b\\b\\f\\n\\r\\t"', '"\\u00e9\\u4E2D"',
                             '"back\\\\u0000slash"', '"\\uD83D\\uDE81x"']):
        raw_at(f"valid_escape_{i}", paper, ("name",), raw)
    add("valid_escaped_key", paper_text.replace('"timing"', '"\\u0074imin\\u0067"').replace('"tp"', '"\\u0074p"'))
    for i, raw in enumerate(["7", "7.0", "0.7E+1", "70e-1", "7.000000000000000000000000000001",
                             "6.99999999999999999999999999", "0.0000000000000000000000000007e28",
                             "7" + "0" * 400 + "e-400", "7." + "0" * 1000]):
        raw_at(f"valid_number_{i}", paper, ("gains", "gamma1"), raw)
    for i, raw in enumerate(["-0", "-0.0", "0e0", "1e-400", "5e-324", "-5e-324", "2.2250738585072011e-308"]):
        raw_at(f"valid_small_{i}", paper, ("initial", "psi_dot_deg_s"), raw)
    for i, raw in enumerate(["10", "1e1", "10.0", "1E1", "100e-1"]):
        raw_at(f"valid_integer_{i}", paper, ("sim", "decimate"), raw)

    # -- duplicates
    for b, doc in bases.items():
        text = json.dumps(doc, indent=1)
        for sec in ("timing", "gains", "sim"):
            body = json.dumps(doc[sec])
            add(f"dup_section_{b}_{sec}_same", text[:-2] + f',\n "{sec}": {body}\n}}')
            add(f"dup_section_{b}_{sec}_first", text.replace(f'"{sec}": {{', f'"{sec}": {{}}, "{sec}": {{', 1))
        for path in rng.sample([p for p in _leaves(doc) if len(p) == 2], 8):
            sec, key = path
            val = json.dumps(doc[sec][key])
            add(f"dup_leaf_{b}_{sec}_{key}_before", text.replace(f'"{sec}": {{', f'"{sec}": {{"{key}": {val}, ', 1))
            add(f"dup_leaf_{b}_{sec}_{key}_after", text.replace(f'"{sec}": {{', f'"{sec}": {{"{key}": 1e9, ', 1))
    add("dup_top_leaf", paper_text.replace('"name"', '"schema": "heli-scenario/1", "name"', 1))
    add("dup_unknown", paper_text.replace('"name"', '"bogus": 1, "bogus": 2, "name"', 1))
    add("dup_triple", paper_text.replace('"tp": 10.0', '"tp": 1, "tp": 2, "tp": 10.0', 1))
    add("dup_two_sections", paper_text.replace('"tp": 10.0', '"tp": 1, "tp": 10.0', 1)
        .replace('"gamma1": 7.0', '"gamma1": 1, "gamma1": 7.0', 1))
    add("dup_after_unknown", paper_text.replace('"name"', '"bogus": 1, "name"', 1)
        .replace('"tp": 10.0', '"tp": 1, "tp": 10.0', 1))
    add("dup_before_unknown", paper_text.replace('"schema"', '"tp0": 1, "schema"', 1)
        .replace('"plant": {', '"plant": {"x": 1, "x": 2, ', 1))
    add("dup_in_leaf_object", paper_text.replace('"name": "', '"name": {"a": 1, "a": 2}, "nam": "', 1))
    add("dup_deeper", paper_text.replace('"xi2": [', '"xi2": [{"a": 1, "a": 2}, ', 1))
    add("dup_escaped_same_name", paper_text.replace('"tp": 10.0', '"tp": 1, "\\u0074p": 10.0', 1))
    add("dup_case_differs", paper_text.replace('"tp": 10.0', '"TP": 1, "tp": 10.0', 1))

    # -- dotted names, alone and with the nested form of the same key
    for key in rng.sample([k for k in scenario.SCHEMA if "." in k.path], 8):
        sec, name = key.path.split(".")
        val = paper.get(sec, {}).get(name, key.default if key.default is not None else 1.0)
        val = list(val) if isinstance(val, tuple) else val
        add(f"dotted_and_nested_{key.path}", paper_text[:-2] + f',\n  "{key.path}": {json.dumps(val)}\n}}')
        add(f"dotted_first_{key.path}", paper_text.replace('"schema"', f'"{key.path}": {json.dumps(val)}, "schema"'))
    add("dotted_issue_example", paper_text.replace('"timing"', '"timing.ts": 0.5, "timing"', 1))
    add("dotted_only", json.dumps({**{k: v for k, v in paper.items() if k != "timing"},
                                   **{f"timing.{k}": v for k, v in paper["timing"].items()}}))
    add("dotted_in_section", paper_text.replace('"gains": {', '"gains": {"xi1.0": 1, ', 1))
    add("dotted_unknown", paper_text.replace('"name"', '"a.b": 1, "name"', 1))
    add("dotted_dot", paper_text.replace('"name"', '".": 1, "name"', 1))
    add("dotted_escaped", paper_text.replace('"name"', '"timing\\u002ets": 9.9, "name"', 1))

    # -- escapes: invalid, at the end, NUL, lone surrogates
    strings = [('"tp_over"', "value"), ('"gamma1"', "key"), ('"paper:', "name"), ('"quanser"', "value"),
               ('"ts"', "key")]
    bad_escapes = ["\\u00zz", "\\x", "\\u12", "\\U0041", "\\'", "\\a", "\\u", "\\u00", "\\0", "\\u+041",
                   "\\u 041", "\\u0x41", "\\uD83D\\u00zz"]
    for i, esc in enumerate(bad_escapes):
        s, where = strings[i % len(strings)]
        add(f"escape_bad_{i}_{where}", paper_text.replace(s, s[:2] + esc + s[2:], 1))
    add("escape_issue_example", paper_text.replace('"ts": 9.9', '"ts": 9.9, "ts\\u00zz": 0.5', 1))
    for i, cut in enumerate(("\\", "\\u", "\\u00", "\\u004", "\\u0041", "\\ud83d", "\\ud83d\\", "\\ud83d\\ude8",
                             "\\ud83d\\ude81", "\\u0041\"")):
        add(f"escape_at_end_{i}", paper_text[:60] + '"x' + cut)
    for i, esc in enumerate(["\\u0000", "\\ud800", "\\udc00", "\\udbff", "\\udfff", "\\ud83d\\u0041", "\\ude81\\ud83d",
                             "\\ud83d\\ud83d\\ude81", "\\ud83d\\\\ude81", "\\uDBFF\\uDFFF", "\\ud800\\u0000"]):
        for s, where in strings[:3]:
            add(f"escape_special_{i}_{where}", paper_text.replace(s, s[:2] + esc + s[2:], 1))
    add("nul_then_syntax_error", paper_text.replace('"paper:', '"pa\\u0000per:', 1)
        .replace('"tp": 10.0', '"tp": 10.0,,'))
    add("syntax_error_then_nul", paper_text.replace('"paper:', '"pa per:,', 1).replace('"tp_over"', '"tp\\u0000"'))
    add("surrogate_then_nan", paper_text.replace('"paper:', '"\\ud800', 1).replace('"gamma1": 7.0', '"gamma1": NaN'))
    add("nan_then_surrogate", paper_text.replace('"paper:', '"paper', 1).replace('"tp_over"', '"\\udc00"')
        .replace('"pitch_amp_deg": 15.0', '"pitch_amp_deg": -Infinity'))

    # -- numbers: huge, tiny, overlong, invalid forms, constants
    gamma = ("gains", "gamma1")
    for i, raw in enumerate(["1e400", "-1e400", "1e309", "1.7976931348623159e308", "1" * 5000, "9" * 4301,
                             "-" + "1" * 400, "1" * 400 + ".5", "0." + "0" * 500 + "1", "1e-400",
                             "1e99999999999999999999", "NaN", "Infinity", "-Infinity", "+1", ".5", "1.", "1e", "1e+",
                             "01", "-01", "00", "0x10", "1_000", "1e5.5", "--1", "1.5.5", "- 1", "inf", "nan",
                             "infinity", "-", "1.0e", "1E-", "Nan", "-NaN", "+Infinity", "1 2", "7,"]):
        raw_at(f"number_{i}", paper, gamma, raw)
    for i, raw in enumerate(["10.5", "1e20", "1" * 5000, "-1", "0", "1e9", "1000000001", "true", '"10"']):
        raw_at(f"integer_{i}", paper, ("sim", "decimate"), raw)

    # -- nesting depth
    for d in (1, 2, 62, 63, 64, 65, 66, 100, 1000, 5000):
        raw_at(f"deep_array_{d}", paper, gamma, "[" * d + "1" + "]" * d)
        raw_at(f"deep_object_{d}", paper, ("reference",), '{"a": ' * d + "1" + "}" * d)
    add("deep_top", "[" * 3000)
    add("deep_unclosed_in_section", paper_text.replace('"gamma1": 7.0', '"gamma1": ' + "[" * 70, 1))
    add("deep_after_error", paper_text.replace('"tp": 10.0', '"tp": 10.0 x', 1)
        .replace('"gamma1": 7.0', '"gamma1": ' + "[" * 70 + "]" * 70, 1))
    add("deep_before_error", paper_text.replace('"timing": {', '"timing": ' + "[" * 70 + "]" * 70 + ", x", 1))
    add("deep_bracket_for_colon", "[" * 63 + '{"a" [1]}' + "]" * 63)
    add("deep_bracket_for_comma", "[" * 64 + "1 [2]" + "]" * 64)
    add("deep_bracket_for_name", "[" * 63 + "{[1]}" + "]" * 63)
    add("deep_bracket_after_comma", "[" * 64 + "1, [2]" + "]" * 64)
    add("deep_in_string", paper_text.replace('"paper:', '"' + "[" * 100, 1))
    add("deep_mixed_64", paper_text.replace('"gamma1": 7.0', '"gamma1": ' + '[{"a": ' * 31 + "[1]" + "}]" * 31, 1))
    add("deep_mixed_65", paper_text.replace('"gamma1": 7.0', '"gamma1": ' + '[{"a": ' * 32 + "[1]" + "}]" * 32, 1))

    # -- line endings and positions
    for b, doc in bases.items():
        text = json.dumps(doc, indent=2)
        broken = text.replace('"qy": 15.0', '"qy": 15.0 oops', 1)
        for eol_name, eol in (("lf", "\n"), ("crlf", "\r\n"), ("cr", "\r"), ("lfcr", "\n\r")):
            add(f"eol_{eol_name}_{b}_error", broken.replace("\n", eol))
            add(f"eol_{eol_name}_{b}_truncated", text.replace("\n", eol)[: len(text) * 2 // 3])
        mixed = "".join(c if c != "\n" else rng.choice(["\n", "\r\n", "\r"]) for c in broken)
        add(f"eol_mixed_{b}_error", mixed)
    add("eol_cr_in_string", paper_text.replace('"paper:', '"pa\rper:', 1))
    add("eol_crlf_before_control", paper_text.replace("\n", "\r\n").replace('"paper:', '"pa\x01per:', 1))

    # -- UTF-8 edges
    pb = paper_text.encode()
    for i, bad in enumerate([b"\xff", b"\xc0\xaf", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\xe2\x82", b"\x80",
                             b"\xc3", b"\xf0\x9f\x9a", b"\xef\xbf\xbe", b"\xf8\x88\x80\x80\x80"]):
        at = pb.index(b"paper:") + 2
        add(f"utf8_{i}_in_string", pb[:at] + bad + pb[at:])
        add(f"utf8_{i}_outside", pb[:10] + bad + pb[10:])
    add("utf8_at_end", pb + b"\xe2\x82")
    add("bom", "\ufeff" + paper_text)
    add("bom_twice", "\ufeff\ufeff" + paper_text)
    add("bom_after_space", " \ufeff" + paper_text)
    wide = "\u00e9\u4e2d\U0001f681" * 5
    add("wide_then_error", paper_text.replace('"paper:', f'"{wide}", "x": 1 2, "n": "', 1))
    add("wide_key_then_error", paper_text.replace('"name"', f'"{wide}": 1 1, "name"', 1))
    add("wide_unknown_key", paper_text.replace('"name"', f'"{wide}": 1, "name"', 1))
    add("nul_byte_in_string", pb.replace(b"paper:", b"pa\x00per:", 1))
    add("nul_byte_outside", pb.replace(b'"gains"', b'\x00"gains"', 1))
    add("nul_byte_at_end", pb + b"\x00")
    for i, c in enumerate(["\x01", "\x1f", "\x7f", "\x0b", "\x0c", "\u00a0", "\u2028", "\ufeff"]):
        add(f"char_{i}_in_string", paper_text.replace('"paper:', f'"pa{c}per:', 1))
        add(f"char_{i}_outside", paper_text.replace('"gains": {', f'"gains":{c}{{', 1))

    # -- truncations
    for b, text in (("paper", paper_text), ("rig", rig_text)):
        cuts = sorted({0, 1, 2, len(text) - 1, len(text) - 2} | set(rng.sample(range(len(text)), 30)))
        for c in cuts:
            add(f"truncated_{b}_{c}", text[:c])

    # -- type changes of leaves and sections
    values: list[Any] = ["str", True, False, None, [], {}, [1.0], {"a": 1}, 7, 7.5,
                         'a long string with "quotes", a \\ backslash, \u00e9, \U0001f681 and more than 40 characters',
                         "\u007f\u0001\n", ["x", 1], [[1.0, 0.0], [0.0, 1.0]]]
    for b, doc in bases.items():
        leaves = _leaves(doc)
        for i in range(30):
            path = rng.choice(leaves)
            add(f"type_{b}_{i}_{'.'.join(path)}", _dump(_put(doc, path, rng.choice(values)), rng))
    for sec in ("gains", "timing", "sim", "rig", "estimates"):
        for i, val in enumerate([7, "x", [], {}, None, [{"a": 1}]]):
            add(f"section_{sec}_{i}", _dump(_put(paper, (sec,), val), rng))
    for i, val in enumerate([[1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [1.0, "2", 3.0], [1.0, None, 3.0], [1.0, 1e400, 3.0],
                             [[1.0]], "1,2,3"]):
        add(f"vector_{i}", _dump(_put(paper, ("estimates",), {"phi0": "given", "phi1": val}), rng))
    for i, val in enumerate([[[0.1, 0, 0], [0, 0.1, 0]], [[0.1, 0, 0], [0, 0.1], [0, 0, 0.1]],
                             [[0.1, 0, 0], [0, 0.1, 0], [0, 0, "0.1"]], [[0.1, 0, 0], [0, 0.1, 0], [0, 0, -0.1]],
                             [[0.1, 0.2, 0], [0, 0.1, 0], [0, 0, 0.1]], [[1.0, 0.9, 0.9], [0.9, 1.0, -0.9],
                                                                         [0.9, -0.9, 1.0]],
                             [[1e7, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], [0.1, 0.1, 0.1]]):
        add(f"matrix_{i}", _dump(_put(paper, ("gains", "xi1"), val), rng))

    # -- missing, unknown, empty, top level
    for path in rng.sample(_leaves(paper), 10):
        add(f"missing_{'.'.join(path)}", _dump(_drop(paper, path), rng))
    for i, (path, val) in enumerate([(("bogus",), 1), (("gains", "gamma9"), 1.0), (("Timing",), {"tp": 1.0}),
                                     (("", ), 1), (("gains", ""), 1), (("plant", "x" * 100), 1),
                                     (("\u00e9\U0001f681" * 30,), 1), (("tab\tkey",), 1), (("rig",), {})]):
        add(f"unknown_{i}", _dump(_put(paper, path, val), rng))
    for i, text in enumerate(["", " \n\t", "[]", "[1, 2]", '"paper"', "7", "null", "{}", "{}{}", "{} x", "{,}",
                              '{"a" 1}', '{"a": 1,}', "[1, 2,]", "[1,\n]", '{"schema": "heli-scenario/1",}',
                              paper_text + " x", paper_text + paper_text, "/* c */" + paper_text,
                              paper_text.replace('"gains": {', '"gains": { // c\n', 1), paper_text.rstrip()[:-1] + ",}",
                              paper_text.replace('"schema"', "'schema'", 1),
                              paper_text.replace('"schema"', "schema", 1),
                              paper_text.replace('"zero"', '"zero",', 1), paper_text.replace(": ", " : ")]):
        add(f"toplevel_{i}", text)

    # -- out of range and cross-key checks
    for key in _number_keys(("number", "integer")):
        path = _path(key)
        for tag, x in (("above", key.hi * (1 + 1e-15) + 1e-300), ("below", key.lo - abs(key.lo) * 1e-15 - 1e-300),
                       ("at_lo", key.lo)):
            if math.isfinite(x) and rng.random() < 0.6:
                add(f"range_{key.path}_{tag}", _dump(_put(paper, path, x), rng))
    for i, (ts, tp) in enumerate([(10.0, 10.0), (11.0, 10.0), (0.0, 1e-300), (9.999999999999998, 10.0)]):
        add(f"ts_tp_{i}", _dump(_put(_put(paper, ("timing", "ts"), ts), ("timing", "tp"), tp), rng))
    for i, sign in enumerate([0.5, 0.0, -0.5, -1.0, 1]):
        add(f"enc_sign_{i}", _dump(_put(rig, ("rig", "enc_sign_y"), sign), rng))

    # -- sim.dt against sim.t_end
    for i, (dt, t_end) in enumerate([(3e-18, 30.0), (5e-324, 30.0), (3e-8, 30.0), (2.9999999999999997e-8, 30.0),
                                     (3.0000000000000004e-8, 30.0), (3.6e-6, 3600.0), (1e-7, 30.0), (0.01, 0.001),
                                     (0.01, 0.01), (0.01, 0.009999999999999998), (1e-9, 1.0),
                                     (1e-9, 1.0000000000000002),
                                     (0.0, 30.0), (1e-4, 1e-300)]):
        for b, doc in bases.items():
            add(f"dt_{i}_{b}", _dump(_put(_put(doc, ("sim", "dt"), dt), ("sim", "t_end"), t_end), rng))

    # -- the size limit
    limit = scenario.MAX_FILE_BYTES
    body = json.dumps(paper)
    add("size_at_limit", body[:-1] + " " * (limit - len(body)) + "}")
    add("size_over_limit", body[:-1] + " " * (limit - len(body) + 1) + "}")
    add("size_big_name", _dump(_put(paper, ("name",), "n" * (limit - 4096)), rng))
    add("size_big_array", json.dumps(_put(paper, gamma, [0] * 300_000)))
    add("size_many_keys", json.dumps({**{f"k{i}": i for i in range(20_000)}, **paper, "k7": 0}))
    add("size_many_dups", json.dumps(paper)[:-1] + ", " + ", ".join(f'"k{i % 5000}": 0' for i in range(20_000)) + "}")

    # -- random edits of the bytes (syntax error positions and messages)
    alphabet = list('{}[],:"\\ 0123456789eE.+-ntfrulsaNI\t\n\r\x00\x01/u') + ["\u00e9", "\U0001f681", "\\u", "\\ud800"]
    texts = [paper_text, rig_text, json.dumps(paper), json.dumps(rig, indent=2).replace("\n", "\r\n")]
    for i in range(N_RANDOM):
        t = rng.choice(texts)
        for _ in range(rng.choice([1, 1, 1, 2, 3])):
            at = rng.randrange(len(t))
            op = rng.randrange(4)
            if op == 0:
                t = t[:at] + t[at + 1:]
            elif op == 1:
                t = t[:at] + rng.choice(alphabet) + t[at:]
            elif op == 2:
                t = t[:at] + rng.choice(alphabet) + t[at + 1:]
            else:
                n = rng.randrange(1, 40)
                t = t[:at] + t[at:at + n] + t[at:]
        add(f"random_{i}", t)
    return out


# ---- running both readers --------------------------------------------------------------------

def _bits(x: Any) -> list[str]:
    return [f"{u:016x}" for u in np.atleast_1d(np.asarray(x, dtype=np.float64)).view(np.uint64)]


def _python(p: Path) -> str:
    try:
        v = scenario.load_vectors(p)
    except scenario.ScenarioError as e:
        return f"err {e}"
    except Exception as e:  # noqa: BLE001 -- any other exception is a finding
        return f"python raised {type(e).__name__}: {e}"
    words = ["ok"]
    for a in (v.refp, v.pc, v.pp, v.x0, v.pp_true, v.t_end, v.dt):
        words += _bits(a)
    words += [str(int(v.values["sim.mode"] == "sampled")), str(v.values["sim.decimate"])]
    return " ".join(words)


def _c(bindir: Path, paths: list[Path]) -> list[str]:
    r = subprocess.run([str(bindir / "heli_test_scenario"), "--batch"], input="".join(f"{p}\n" for p in paths),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.split("\n")[:-1]
    assert len(lines) == len(paths), (len(lines), len(paths))
    return lines


@pytest.fixture(scope="module")
def results(bindir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[str, str, str]]:
    d = tmp_path_factory.mktemp("corpus")
    corpus = _corpus()
    paths = []
    for i, data in enumerate(corpus.values()):
        p = d / f"{i:04d}.json"
        p.write_bytes(data)
        paths.append(p)
    c = _c(bindir, paths)
    return {name: (str(p), _python(p), c_line) for (name, p, c_line) in zip(corpus, paths, c, strict=True)}


def test_both_readers_agree_on_every_file(results: dict[str, tuple[str, str, str]]) -> None:
    bad = [(name, py, c) for name, (_, py, c) in results.items() if py != c]
    n_ok = sum(py.startswith("ok ") for _, py, _ in results.values())
    print(f"\n[reader agreement] {len(results)} files: {n_ok} accepted, {len(results) - n_ok} rejected, "
          f"{len(results) - len(bad)} agree, {len(bad)} disagree")
    assert not bad, "\n".join(f"{n}:\n  Python: {py[:300]}\n  C:      {c[:300]}" for n, py, c in bad[:15])
    assert len(results) >= 700
    assert n_ok >= 100 and len(results) - n_ok >= 500
    # every message names the file, a schema key, or the name in the file that is wrong
    keys = {k.path for k in scenario.SCHEMA}
    for name, (p, py, _) in results.items():
        if py.startswith("err "):
            first, rest = py[4:].split(": ", 1)
            assert first in keys or first in (p, "scenario") or rest.startswith(
                ("unknown key", "duplicate key", "dotted key name", "expected an object", "empty section")), (name, py)


def _msg(results: dict[str, tuple[str, str, str]], name: str) -> str:
    p, py, _ = results[name]
    assert py.startswith("err "), (name, py)
    return py[4:].replace(p, "<file>")


@pytest.mark.parametrize("name, message", [
    # the adversarial pass's findings
    ("escape_issue_example", "<file>: invalid JSON at line 10 column 41: Invalid \\uXXXX escape"),
    ("dotted_issue_example", "timing.ts: dotted key name (write keys nested)"),
    ("dup_triple", "timing.tp: duplicate key"),
    ("dup_two_sections", "timing.tp: duplicate key"),
    ("dup_before_unknown", "plant.x: duplicate key"),
    ("dup_after_unknown", "timing.tp: duplicate key"),
    ("dup_escaped_same_name", "timing.tp: duplicate key"),
    ("escape_special_1_value", "<file>: invalid JSON at line 10 column 51: Lone surrogate escape (\\ud800 to \\udfff) "
                               "in a string"),
    ("size_over_limit", "<file>: cannot read: larger than 1048576 bytes"),
    ("number_4", "gains.gamma1: must be finite, got inf"),
    ("number_5", "gains.gamma1: must be finite, got inf"),
    ("dt_0_paper", "sim.dt: sim.t_end / sim.dt = 1e+19 steps, more than 1e9 (got dt=3e-18, t_end=30.0)"),
    ("dt_7_paper", "sim.dt: must be <= sim.t_end (got dt=0.01, t_end=0.001)"),
    ("eol_cr_paper_error", "<file>: invalid JSON at line 69 column 16: Expecting ',' delimiter"),
    ("eol_crlf_paper_error", "<file>: invalid JSON at line 69 column 16: Expecting ',' delimiter"),
    ("wide_then_error", "<file>: invalid JSON at line 3 column 37: Expecting ',' delimiter"),
    ("nul_then_syntax_error", "<file>: invalid JSON at line 10 column 25: Expecting property name enclosed in "
                              "double quotes"),
    ("surrogate_then_nan", "<file>: invalid JSON at line 3 column 12: Lone surrogate escape (\\ud800 to \\udfff) "
                           "in a string"),
    ("deep_mixed_65", "<file>: invalid JSON at line 12 column 232: Nested deeper than 64 levels"),
    ("toplevel_12", "<file>: invalid JSON at line 1 column 8: Illegal trailing comma before end of object"),
    ("toplevel_13", "<file>: invalid JSON at line 1 column 6: Illegal trailing comma before end of array"),
    ("wide_unknown_key", "\\u00e9\\u4e2d\\ud83d\\ude81\\u00e9\\u4e2d...: unknown key"),
])
def test_documented_messages(results: dict[str, tuple[str, str, str]], name: str, message: str) -> None:
    assert _msg(results, name) == message


def test_valid_variants_accepted(results: dict[str, tuple[str, str, str]]) -> None:
    for name, (_, py, _) in results.items():
        if name.startswith("valid_") or name in ("paper", "rig", "size_at_limit", "size_big_name"):
            assert py.startswith("ok "), (name, py)


def test_corpus_is_deterministic() -> None:
    a: Callable[[], dict[str, bytes]] = _corpus
    assert a() == a()
