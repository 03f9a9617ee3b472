"""Processor in the loop: the float32 law and period on a Cortex-M4F under QEMU against the host.

The same C (``harness/embedded/src/heli_pil.c`` over ``generated/*_f32.c`` and
``harness/period_f32``) runs on the target (``qemu-system-arm -M mps2-an386``,
semihosting) and on the host; both read the same test vectors from a file and
write their outputs to one. The comparisons and their bounds:

* **bit-identical where the same operations are executed**: the host build
  that replays the target's libm results (``heli_pil_replay``, the libm hook of
  ``src/pil_libm_hook.h``) equals the target in every bit of every output, at
  stress points of the law and over a period sequence; the tracing build
  equals the plain target build bit for bit (the hook changes nothing);
  the law's sin/cos are generated C (``heli_sin_f32``/``heli_cos_f32``,
  codegen/trig_f32.py), so they are among the same operations: only tanhf
  and powf are replayed;
* **where libm differs** (newlib's tanhf/powf against glibc's), on the very
  arguments the target's law passed: at most 1 ulp (LIBM_ULP);
* **against the host double build**: along the rig scenario's trajectory
  (``scenarios/rig.json``), every output port of the float32 target law within
  REL_F64 of the float64 law, relative to the port's largest magnitude over the
  trajectory.

Also: the no-heap proof (no heap symbol in the image; a program that calls
malloc fails to link), no libm double symbol in the float32 image (and the
check finds them in a probe that calls ``sin``), the static stack analysis
against ``-fstack-usage``, the instruction counting, and the footprint goals
of issue 16 (law .text with its libm <= 8 KiB, worst-case stack <= 512 B).

Skipped only when the cross compiler or QEMU is not installed
(``tools/bootstrap.sh`` installs them).
"""

from __future__ import annotations

import ctypes
import ctypes.util
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.tools import bench_embedded as be

from heli_ptc import ROOT

pytestmark = pytest.mark.skipif(bool(be.tools_missing()),
                                reason=f"processor-in-the-loop needs {', '.join(be.tools_missing())} "
                                       "(install: tools/bootstrap.sh)")

#: newlib vs glibc (tanhf, powf) on the law's arguments (measured: 1, 1 ulp).
LIBM_ULP = 1
#: float32 target law vs the float64 host law along the rig trajectory, relative to each port's
#: largest magnitude (measured 1.6e-6, on u, over the first 10 s).
REL_F64 = 1e-4
N_STRESS = 2000


@pytest.fixture(scope="module")
def builds():
    """The float32 target image and host builds, and the float64 host build."""
    return {"m4f": be.build("m4f", "float32"), "host": be.build("host", "float32"),
            "host64": be.build("host", "float64", targets=("heli_pil",))}


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("pil")


def _stress_points() -> dict[str, np.ndarray]:
    """The pointwise test's input points of heli_ctrl_step and heli_reference (edge cases included)."""
    from heli_ptc.codegen.exports import by_name
    from test_pointwise import make_points

    def named(export: str) -> dict[str, np.ndarray]:
        return dict(zip([p.name for p in by_name(export).inputs], make_points(export, N_STRESS), strict=True))

    ctl, ref = named("heli_ctrl_step"), named("heli_reference")
    return {"t": ctl["t"], "z": ctl["z"], "est": ctl["est"], "refp": ref["refp"], "pc": ctl["pc"], "pp": ctl["pp"]}


@pytest.fixture(scope="module")
def stress(builds, work):
    """The law at the stress points: target plain and tracing, host plain and replaying."""
    be.write_law_points(work / "stress.bin", _stress_points(), "float32")
    fin, fout = be.law_layout()
    log = {
        "m4f": be.run_target(builds["m4f"] / "heli_pil.elf", ["law", "stress.bin", "o_m4f.bin"], work),
        "trace": be.run_target(builds["m4f"] / "heli_pil_trace.elf", ["law", "stress.bin", "o_trace.bin",
                                                                      "trace.bin"], work),
        "host": be.run_host(builds["host"] / "heli_pil", ["law", "stress.bin", "o_host.bin"], work),
        "replay": be.run_host(builds["host"] / "heli_pil_replay", ["law", "stress.bin", "o_replay.bin",
                                                                   "trace.bin"], work),
    }
    out = {k: be.read_output(work / f"o_{k}.bin", "float32", fin, fout) for k in log}
    return out, log, np.fromfile(work / "trace.bin", dtype="<f8").reshape(-1, 4)


def _law_libm_calls() -> dict[str, int]:
    """libm call sites in the float32 law's generated files (the manifest's f32 variant of heli_reference and
    heli_ctrl_step): CasADi's code has no loops or branches around them, so each runs once per evaluation."""
    import json
    import re

    from heli_ptc.codegen.float32 import LIBM_FLOAT

    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    var = next(v for v in manifest["variants"] if v["precision"] == "float32")
    files = {e["file"] for e in var["exports"] if e["of"] in ("heli_reference", "heli_ctrl_step")}
    text = "".join((ROOT / "generated" / f).read_text() for f in sorted(files))
    calls: dict[str, int] = {}
    for name in LIBM_FLOAT:
        n = len(re.findall(rf"\b{name}f\s*\(", text))
        if n:
            calls[name + "f"] = n
    return calls


def _trace_functions(console: str) -> dict[str, tuple[int, int]]:
    """name -> (trace id, number of arguments), from the tracing program's "libm functions=" line."""
    listed = be.console_values(console, "libm")["functions"]
    out = {}
    for item in listed.split(","):
        fid, spec = item.split(":")
        name, nargs = spec.split("/")
        out[name] = (int(fid), int(nargs))
    return out


def test_the_libm_hook_covers_the_laws_libm_calls(stress):
    calls = _law_libm_calls()
    hooked = _trace_functions(stress[1]["trace"])
    assert calls, "no libm call found in the float32 law's generated files"
    assert set(calls) <= set(hooked), f"extend src/pil_libm_hook.h and pil_libm.c: {set(calls) - set(hooked)}"


def test_replaying_the_targets_libm_the_host_is_bit_identical(stress):
    out, log, _ = stress
    rep = be.console_values(log["replay"], "libm")
    assert int(rep["mismatches"]) == 0, log["replay"]
    assert int(rep["calls"]) == sum(_law_libm_calls().values()) * N_STRESS
    for port in out["m4f"]:
        assert out["m4f"][port].shape[0] == N_STRESS
        np.testing.assert_array_equal(out["replay"][port].view(np.uint32), out["m4f"][port].view(np.uint32),
                                      err_msg=f"port {port}")
        np.testing.assert_array_equal(out["trace"][port].view(np.uint32), out["m4f"][port].view(np.uint32),
                                      err_msg=f"port {port} (the trace hook changed a result)")


def test_the_reference_is_bit_identical_without_a_replay(stress):
    """heli_reference_f32 calls no libm (sin/cos are generated C): the plain host build (glibc) and the
    target agree in every bit of the reference at the stress points (t up to 1000 t_p)."""
    out, _, _ = stress
    np.testing.assert_array_equal(out["host"]["r"].view(np.uint32), out["m4f"]["r"].view(np.uint32))


def _glibc():
    name = ctypes.util.find_library("m")
    if name is None:
        pytest.fail("the host's libm (glibc) was not found")
    return ctypes.CDLL(name)


def test_newlib_and_glibc_libm_on_the_laws_arguments(stress, record_property):
    _, log, trace = stress
    libm = _glibc()
    for name, (fid, nargs) in _trace_functions(log["trace"]).items():
        if name not in _law_libm_calls():
            continue  # a hooked function the float32 law does not call (the double ones)
        f = getattr(libm, name)
        f.restype = ctypes.c_float
        f.argtypes = [ctypes.c_float] * nargs
        sel = trace[trace[:, 0] == fid]
        assert len(sel) > 100, f"{name}: the law called it {len(sel)} times"
        host = np.array([f(*(float(a) for a in row[1:1 + nargs])) for row in sel], dtype=np.float32)
        target = sel[:, 3].astype(np.float32)
        ulp = be.ulp_distance(target, host)
        record_property(f"{name}_ulp_max", int(ulp.max()))
        assert ulp.max() <= LIBM_ULP, (name, sel[np.argmax(ulp)])


def test_float32_target_against_the_float64_host_law(builds, work, record_property):
    from heli_ptc.models import scenario
    from heli_ptc.tools import sim_api

    v = scenario.load_vectors(ROOT / "scenarios" / "rig.json")
    res = sim_api.simulate(v, integrator="rk4", t_end=10.0, dt=1e-4, decimate=100)
    pts = be.law_points(res.t, res.x, v.refp, v.pc, v.pp)
    be.write_law_points(work / "traj32.bin", pts, "float32")
    be.write_law_points(work / "traj64.bin", pts, "float64")
    be.run_target(builds["m4f"] / "heli_pil.elf", ["law", "traj32.bin", "t_m4f.bin"], work)
    be.run_host(builds["host64"] / "heli_pil", ["law", "traj64.bin", "t_f64.bin"], work)
    fin, fout = be.law_layout()
    m = be.read_output(work / "t_m4f.bin", "float32", fin, fout)
    d = be.read_output(work / "t_f64.bin", "float64", fin, fout)
    for port in m:
        scale = np.max(np.abs(d[port]), axis=0)
        rel = np.abs(m[port].astype(float) - d[port]) / np.where(scale > 0, scale, 1.0)
        record_property(f"rel_{port}", float(rel.max()))
        assert rel.max() <= REL_F64, (port, rel.max())


# ---- the period -------------------------------------------------------------------------------------------

def _rig_period_inputs(work: Path, scen: Path, t_end: float = 2.0) -> tuple[int, int]:
    """The scenario's period configuration (heli_f32_sim --dump-config: the C's) and the encoder counts of
    its closed-loop trajectory at its sample rate; returns (periods, configuration words)."""
    from heli_ptc.models import scenario, signals
    from heli_ptc.tools import sim_api

    v = scenario.load_vectors(scen)
    val = v.values
    words = be.period_config(scen, work / "cfg.bin")
    period = 1.0 / val["rig.sample_rate_hz"]
    counts_rev = np.array([val["rig.enc_counts_p"], val["rig.enc_counts_y"]])
    sign = np.array([val["rig.enc_sign_p"], val["rig.enc_sign_y"]])
    res = sim_api.simulate(v, integrator="rk4", t_end=t_end, dt=1e-4, decimate=int(round(period / 1e-4)))
    gain = sign * 2.0 * np.pi / counts_rev
    theta, psi = (res.x[:, signals.X.index(name)] for name in ("theta", "psi"))
    ang = np.column_stack([theta - np.radians(val["rig.theta_rest_deg"]), psi])
    counts = np.floor(ang / gain + 0.5).astype(np.int64)
    k = np.arange(len(res.t))
    be.write_loop_sequence(work / "seq.bin", k, counts)
    return len(k), words


@pytest.fixture(scope="module", params=["filter", "kalman"])
def period(request, builds, tmp_path_factory):
    """The period over the rig scenario's readings with either estimator (rig.estimator), on the target plain
    and tracing, on the host plain and replaying the target's libm."""
    import json

    work = tmp_path_factory.mktemp(f"loop_{request.param}")
    d = json.loads((ROOT / "scenarios" / "rig.json").read_text())
    d["rig"]["estimator"] = request.param
    (work / "scenario.json").write_text(json.dumps(d))
    n, words = _rig_period_inputs(work, work / "scenario.json")
    log = {
        "m4f": be.run_target(builds["m4f"] / "heli_pil.elf", ["loop", "cfg.bin", "seq.bin", "l_m4f.bin"], work),
        "trace": be.run_target(builds["m4f"] / "heli_pil_trace.elf", ["loop", "cfg.bin", "seq.bin", "l_trace.bin",
                                                                      "ltrace.bin"], work),
        "host": be.run_host(builds["host"] / "heli_pil", ["loop", "cfg.bin", "seq.bin", "l_host.bin"], work),
        "replay": be.run_host(builds["host"] / "heli_pil_replay", ["loop", "cfg.bin", "seq.bin", "l_replay.bin",
                                                                   "ltrace.bin"], work),
    }
    fc, fo = be.loop_layout(words)
    return n, {k: be.read_output(work / f"l_{k}.bin", "float32", fc, fo) for k in log}, log


def test_period_sequence_bit_identical_with_the_targets_libm(period):
    n, out, log = period
    assert int(be.console_values(log["replay"], "libm")["mismatches"]) == 0
    assert out["m4f"]["status"].shape[0] == n
    assert np.all(out["m4f"]["status"] == 0), "the period refused a reading of the rig trajectory"
    for port in out["m4f"]:
        for other in ("replay", "trace"):
            np.testing.assert_array_equal(out[other][port].view(np.uint32), out["m4f"][port].view(np.uint32),
                                          err_msg=f"{other}: {port}")


def test_period_sequence_host_libm(period, record_property):
    """With glibc, the volts stay close: the same statuses, |dV| a few float ulps of V_max."""
    _, out, _ = period
    np.testing.assert_array_equal(out["host"]["status"], out["m4f"]["status"])
    dv = np.abs(out["host"]["v"].astype(float) - out["m4f"]["v"].astype(float))
    record_property("period_dv_max_volts", float(dv.max()))
    assert dv.max() <= 1e-3, dv.max()


# ---- the image: no heap, no double, stack, instructions -----------------------------------------------

def _symbols(elf: Path) -> set[str]:
    return set(be.call_graph(elf))


def test_no_heap_in_the_image(builds):
    elf = builds["m4f"] / "heli_pil.elf"
    bad = sorted(s for s in _symbols(elf) if be.HEAP_SYMBOLS.match(s))
    assert not bad, f"heap functions linked: {bad}"
    kept = be.map_sections(builds["m4f"] / "heli_pil.map")
    assert not [s for s in kept if any(be.HEAP_SYMBOLS.match(x) for x in s.symbols)]


def test_malloc_fails_the_targets_link(builds):
    r = be._run(["cmake", "--build", builds["m4f"], "--target", "heli_heap_probe"])
    assert r.returncode != 0, "a program calling malloc linked: the image could allocate"
    assert "undefined reference to `_sbrk'" in r.stdout + r.stderr


def test_no_double_in_the_float32_image(builds):
    bad = sorted(s for s in _symbols(builds["m4f"] / "heli_pil.elf") if be.DOUBLE_SYMBOLS.match(s))
    assert not bad, f"double-precision libm / soft-double functions in the float32 image: {bad}"


def test_the_double_check_finds_double(builds):
    """The check of the test above, on a probe image that calls sin(double): it must see it."""
    r = be._run(["cmake", "--build", builds["m4f"], "--target", "heli_double_probe"])
    assert r.returncode == 0, r.stdout + r.stderr
    found = {s for s in _symbols(builds["m4f"] / "heli_double_probe.elf") if be.DOUBLE_SYMBOLS.match(s)}
    assert {"sin", "__aeabi_dmul"} <= found, found


def test_static_stack_analysis_agrees_with_gcc(builds):
    """Every frame the analyser reads from the disassembly equals GCC's -fstack-usage one."""
    graph = be.call_graph(builds["m4f"] / "heli_pil.elf")
    su = be.stack_usage_files(builds["m4f"])
    common = [f for f in su if f in graph]
    assert len(common) > 40
    wrong = [(f, graph[f].frame, su[f]) for f in common if graph[f].frame != su[f]]
    assert not wrong, wrong


def test_painted_stack_within_the_static_bound(stress, builds):
    graph = be.call_graph(builds["m4f"] / "heli_pil.elf")
    static = max(be.worst_stack(graph, e)[0] for e in be.LAW_ENTRIES["float32"])
    painted = int(be.console_values(stress[1]["m4f"], "law")["stack_bytes"])
    assert 0 < painted <= static


def test_instruction_counting_is_calibrated_and_deterministic(builds, work):
    elf = builds["m4f"] / "heli_pil.elf"
    ipt = be.insns_per_tick(elf, work, n=200_000)
    assert ipt == pytest.approx(40.0, rel=1e-3)  # 1 ns per instruction, SysTick at 25 MHz
    pts = {k: v[:1] for k, v in _stress_points().items()}
    be.write_law_points(work / "one.bin", pts, "float32")
    a = be.console_values(be.run_target(elf, ["bench", "one.bin", "200"], work), "bench")
    b = be.console_values(be.run_target(elf, ["bench", "one.bin", "200"], work), "bench")
    assert a == b and int(a["ticks_n"]) > 0


# ---- the goals of issue 16 ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def law_fp(builds):
    graph = be.call_graph(builds["m4f"] / "heli_pil.elf")
    sections = be.map_sections(builds["m4f"] / "heli_pil.map")
    return be.part_footprint(sections, graph, be.LAW_ENTRIES["float32"]), graph


def test_law_own_code_within_8_kib(law_fp, record_property):
    fp, _ = law_fp
    record_property("law_text_with_libm", fp.text)
    record_property("law_code_own", fp.code_own)
    assert 0 < fp.code_own <= be.GOAL_LAW_TEXT
    assert fp.data == 0 and fp.bss == 0


def test_law_text_with_its_libm_within_8_kib(law_fp, record_property):
    record_property("law_text_with_libm", law_fp[0].text)
    assert law_fp[0].text <= be.GOAL_LAW_TEXT


def test_law_worst_case_stack_within_512_bytes(law_fp, record_property):
    worst = max(be.worst_stack(law_fp[1], e)[0] for e in be.LAW_ENTRIES["float32"])
    record_property("law_stack", worst)
    assert worst <= be.GOAL_STACK


def test_float32_law_reaches_no_libm_trigonometry(law_fp):
    """sin/cos are the generated heli_sin_f32/heli_cos_f32 (codegen/trig_f32.py): newlib's sinf/cosf and their
    Payne-Hanek reduction (a 416 B frame, 1.7 KiB; what missed both goals before) are not in the law's graph."""
    reach = be.reachable(law_fp[1], be.LAW_ENTRIES["float32"])
    assert {"heli_sin_f32", "heli_cos_f32"} <= reach, sorted(reach)
    libm_trig = {"sinf", "cosf", "__ieee754_rem_pio2f", "__kernel_rem_pio2f", "__kernel_sinf", "__kernel_cosf"}
    assert not reach & libm_trig, sorted(reach & libm_trig)
