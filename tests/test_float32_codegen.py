"""The float32 variant of the period exports (issue 16): precision in manifest and banners, the mechanical
rewrite (codegen/float32.py), the strict single-precision compile, the drift check on the float32 files."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import pytest
from heli_ptc.codegen import api
from heli_ptc.codegen import generate as gen
from heli_ptc.codegen.exports import PERIOD_EXPORTS, build, by_name
from heli_ptc.codegen.float32 import Float32Error, float_literal, to_float32
from heli_ptc.codegen.loader_f32 import FLOAT32_FLAGS

from heli_ptc import ROOT

#: libm's double functions a float32 object must not call (any would mean a promotion to double).
DOUBLE_LIBM = ("sin", "cos", "tan", "tanh", "exp", "log", "pow", "sqrt", "fabs", "fmin", "fmax", "floor", "ceil",
               "atan2", "asin", "acos", "atan", "sinh", "cosh", "expm1", "log1p", "hypot", "erf", "round")


@pytest.fixture(scope="module")
def rendered():
    return gen.render(gen.load_options())


def test_every_banner_and_the_manifest_name_the_precision(rendered):
    files, manifest = rendered
    f32 = {n for n in files if "_f32." in n}
    assert f32 >= {"heli_api_f32.h", "heli_api_f32.c", "heli_ctrl_f32.c", "heli_reference_f32.c", "heli_kf_f32.h"}
    for name, text in files.items():
        want = "float32" if name in f32 else "float64"
        assert f" * precision: {want}\n" in text[:700], name
    assert manifest["precision"] == "float64"
    variants = {v["precision"]: v for v in manifest["variants"]}
    assert variants["float64"]["suffix"] == "" and variants["float32"]["suffix"] == "_f32"
    assert [e["of"] for e in variants["float32"]["exports"]] == list(PERIOD_EXPORTS)
    assert [e["name"] for e in variants["float32"]["exports"]] == [f"{n}_f32" for n in PERIOD_EXPORTS]
    assert {e["file"] for v in variants.values() for e in v["exports"]} <= set(files)
    assert '#define HELI_API_F32_PRECISION "float32"' in files["heli_api_f32.h"]


def test_float_literal_rounds_to_nearest_float_and_refuses_what_does_not_fit():
    import numpy as np

    assert float_literal("6.2831853071795862e+00") == "6.2831855e+00f"
    assert np.float32(float(float_literal("0.1")[:-1])) == np.float32(0.1)
    assert float_literal("0.") == "0.e+00f"
    with pytest.raises(Float32Error, match="1e300: does not fit a float"):
        float_literal("1e300")
    with pytest.raises(Float32Error, match="rounds to 0"):
        float_literal("1e-50")


def test_rewrite_touches_code_only_and_refuses_leftover_double():
    src = 'x=tanh(a)+casadi_sq(2.5e-01); /* sin(1.0) 3.8.2 */ s="pow(1.5)"; y=fabs(x)*1.;'
    out = to_float32(src)
    assert out == 'x=tanhf(a)+casadi_sq(2.5e-01f); /* sin(1.0) 3.8.2 */ s="pow(1.5)"; y=fabsf(x)*1.e+00f;'
    # sin and cos become the generated float functions (codegen/trig_f32.py), declared by their header
    out = to_float32('#include <math.h>\n\nx=sin(a)*cos(b); /* sin(1.0) */')
    assert out == '#include <math.h>\n#include "heli_trig_f32.h"\n\nx=heli_sin_f32(a)*heli_cos_f32(b); /* sin(1.0) */'
    with pytest.raises(Float32Error, match="no '#include <math.h>'"):
        to_float32("x=cos(a);")
    with pytest.raises(Float32Error, match="'double'"):
        to_float32("double x = 1;")
    with pytest.raises(Float32Error, match="suffix"):
        to_float32("x = 1.5f;")


def _compile(sources: list[Path], includes: list[Path], flags: tuple[str, ...], obj_dir: Path
             ) -> subprocess.CompletedProcess[str]:
    inc = [a for d in includes for a in ("-I", str(d))]
    flags = tuple(f for f in flags if f not in ("-shared", "-fPIC"))
    return subprocess.run(["cc", *flags, "-c", *inc, *map(str, sources)], cwd=obj_dir, capture_output=True, text=True)


def test_f32_c_compiles_with_double_promotion_as_error_and_calls_no_double_libm(tmp_path):
    """generated/*_f32.c and the float period (harness/period_f32/heli_period_f32.c) under -Wdouble-promotion
    -Wfloat-conversion -Werror; the objects' undefined symbols are float libm only."""
    srcs = sorted((ROOT / "generated").glob("*_f32.c")) + [ROOT / "harness" / "period_f32" / "heli_period_f32.c"]
    r = _compile(srcs, [ROOT / "generated", ROOT / "harness" / "period_f32"],
                 FLOAT32_FLAGS, tmp_path)
    assert r.returncode == 0, r.stderr
    objs = sorted(tmp_path.glob("*.o"))
    assert len(objs) == len(srcs)
    nm = subprocess.run(["nm", "-u", *map(str, objs)], capture_output=True, text=True, check=True).stdout
    undefined = {ln.split()[-1] for ln in nm.splitlines() if ln.strip() and not ln.endswith(":")}
    assert not undefined & set(DOUBLE_LIBM), sorted(undefined & set(DOUBLE_LIBM))
    assert {"tanhf", "powf"} <= undefined, sorted(undefined)
    assert not {"sinf", "cosf"} & undefined, "sin/cos are the generated heli_sin_f32/heli_cos_f32 (trig_f32.py)"


def test_casadi_real_float_alone_fails_the_strict_compile(tmp_path):
    """The check can fail: CasADi's own casadi_real = float output (double literals, double libm) does not
    compile under the same flags; the rewrite is what makes it single precision."""
    e = by_name("heli_ctrl_step")
    cg = ca.CodeGenerator("plain_ctrl.c", {"with_header": True, "casadi_real": "float",
                                            "casadi_int": "long long int"})
    cg.add(build(e, gen.load_options()["casadi_options"], "plain_ctrl"))
    with tempfile.TemporaryDirectory() as td:
        cg.generate(td + "/")
        text = Path(td, "plain_ctrl.c").read_text()
    (tmp_path / "plain_ctrl.c").write_text(text)
    r = _compile([tmp_path / "plain_ctrl.c"], [], (*FLOAT32_FLAGS, "-Wno-unused-parameter"), tmp_path)
    assert r.returncode != 0 and "double-promotion" in r.stderr, r.stderr[-2000:]
    (tmp_path / "rewritten.c").write_text(to_float32(text))
    r = _compile([tmp_path / "rewritten.c"], [ROOT / "generated"], (*FLOAT32_FLAGS, "-Wno-unused-parameter"),
                 tmp_path)
    assert r.returncode == 0, r.stderr


def test_f32_rewrite_leaves_structure_as_casadi_wrote_it(rendered):
    """Rule 3: apart from constants and libm names the float32 C is CasADi's (same statements)."""
    files, _ = rendered
    norm_lit = re.compile(r"(?<![\w.])(?:\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)f?(?![\w.])")
    norm_fn = re.compile(r"\b(sin|cos|tanh|pow|sqrt|fabs)f?\(")

    def body(text: str) -> str:
        text = text.split("*/", 1)[1]  # after our banner
        text = text.replace("_f32", "").replace("casadi_real float", "casadi_real double")
        text = text.replace('#include "heli_trig.h"\n', "").replace("heli_sin(", "sin(").replace("heli_cos(", "cos(")
        return norm_fn.sub(r"\1(", norm_lit.sub("L", text))

    assert body(files["heli_ctrl_f32.c"]) == body(files["heli_ctrl.c"])
    assert body(files["heli_reference_f32.c"]) == body(files["heli_reference.c"])


def test_drift_check_covers_generated_f32(rendered, tmp_path, monkeypatch):
    """A hand edit and a deleted float32 file are reported by the check (and a stray file)."""
    monkeypatch.setattr(gen, "render", lambda opts: rendered)  # the module's render, not two more (2 s each)
    g = tmp_path / "generated"
    shutil.copytree(ROOT / "generated", g)
    assert gen.check(g) == []
    c = g / "heli_ctrl_f32.c"
    c.write_text(c.read_text().replace("tanhf(", "tanh(", 1))
    (g / "heli_velfilt_f32.h").unlink()
    (g / "notes_f32.c").write_text("/* stray */\n")
    problems = gen.check(g)
    text = "\n".join(problems)
    assert "generated/heli_ctrl_f32.c: differs from what models/ generate" in text, text
    assert "generated/heli_ctrl_f32.c: does not match its manifest hash" in text, text
    assert "generated/heli_velfilt_f32.h: missing" in text, text
    assert "generated/notes_f32.c: not produced by the generator" in text, text
    m = json.loads((g / "manifest.json").read_text())
    assert "heli_ctrl_f32.c" in m["outputs"]


def test_float32_variant_is_the_period_exports():
    assert [e.name for e in api.FLOAT32.exports] == list(PERIOD_EXPORTS)
    assert api.FLOAT32.real == "float" and api.FLOAT64.exports == tuple(gen.EXPORTS)
