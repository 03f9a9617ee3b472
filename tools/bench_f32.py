"""Host time of the float32 law against the float64 law, side by side: ``python -m heli_ptc.tools.bench_f32``.

The driver ``harness/period_f32/bench_law_f32.c`` calls the generated ``heli_reference`` +
``heli_ctrl_step`` and their float32 variants (``generated/*_f32.c``) on the same points -- the states of the
paper scenario's float64 run (``heli_f32_sim``, every 100th RK4 step, 3001 points) -- double and float
interleaved in every repeat; the result is the median over the repeats of each time and of the per-repeat
ratio float32/float64, per build (rig ``-O2``, equivalence ``-O2 -ffp-contract=off``). The lead's
``tools/bench.py`` can add :func:`render` of :func:`measure` to BENCHMARKS.md. This is the host (x86-64
with SSE, where float and double arithmetic cost the same); the
target's figures are the qemu branch's.

``harness/period_f32/bench_law_f32.c`` holds at most 4096 points.
"""

from __future__ import annotations

import argparse
import io
import platform
import statistics
import subprocess
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from heli_ptc.models import scenario, signals

import heli_ptc
from heli_ptc import ROOT

GENERATED = ROOT / "generated"
DRIVER = ROOT / "harness" / "period_f32" / "bench_law_f32.c"
BUILD = heli_ptc.build_dir("bench_f32")
SCENARIO = ROOT / "scenarios" / "paper.json"
#: Build name -> compiler flags (as tools/bench.py CONFIGS "rig" and "equiv").
FLAGS: dict[str, tuple[str, ...]] = {"rig": ("-O2",), "equiv": ("-O2", "-ffp-contract=off")}
STRICT = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wno-unused-parameter")


def _points() -> np.ndarray:
    """The law's inputs at every 100th step of the paper scenario's float64 run; shape (3001, NP)."""
    from heli_ptc.tools import harness

    bdir = harness.build("equiv", targets=("heli_f32_sim",))
    r = subprocess.run([str(bdir / "heli_f32_sim"), str(SCENARIO), "--precision", "float64", "--decimate", "100"],
                       capture_output=True, text=True, check=True)
    run = np.genfromtxt(io.StringIO(r.stdout), delimiter=",", names=True)
    v = scenario.load_vectors(SCENARIO)
    n = len(run)
    cols = [run["t"][:, None], np.column_stack([run[k] for k in signals.Z.names]),
            np.column_stack([run[k] for k in signals.EST.names])]
    cols += [np.tile(a, (n, 1)) for a in (v.refp, v.pc, v.pp)]
    return np.hstack(cols)


def _build(name: str) -> Any:
    BUILD.mkdir(parents=True, exist_ok=True)
    exe = BUILD / f"bench_law_f32_{name}"
    srcs = [DRIVER, GENERATED / "heli_reference.c", GENERATED / "heli_ctrl.c",
            GENERATED / "heli_reference_f32.c", GENERATED / "heli_ctrl_f32.c", GENERATED / "heli_trig_f32.c"]
    cmd = ["cc", *STRICT, *FLAGS[name], "-I", str(GENERATED), *map(str, srcs), "-o", str(exe), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def measure(quick: bool = False) -> dict[str, Any]:
    """Time both laws in each build.

    Parameters
    ----------
    quick : bool
        5 repeats instead of 31 (a smoke test; not numbers to read).

    Returns
    -------
    dict
        ``builds``: build name -> ``f64_ns``, ``f32_ns`` (medians, ns per law evaluation), ``ratio`` (median of
        the per-repeat float32/float64 ratios), ``repeats``; ``points``; ``machine``.
    """
    pts = _points()
    BUILD.mkdir(parents=True, exist_ok=True)
    pfile = BUILD / "points.bin"
    np.concatenate([[float(len(pts))], pts.ravel()]).astype("<f8").tofile(pfile)
    reps = 5 if quick else 31
    out: dict[str, Any] = {"builds": {}, "points": len(pts), "machine": f"{platform.machine()}, "
                           f"{platform.processor() or 'cpu ?'}"}
    for name in FLAGS:
        exe = _build(name)
        r = subprocess.run([str(exe), str(pfile), str(reps)], capture_output=True, text=True, check=True)
        rows = [ln.split() for ln in r.stdout.splitlines() if ln.startswith("repeat ")]
        f64 = [float(cols[3]) for cols in rows]
        f32 = [float(cols[5]) for cols in rows]
        out["builds"][name] = {"f64_ns": statistics.median(f64), "f32_ns": statistics.median(f32),
                               "ratio": statistics.median(b / a for a, b in zip(f64, f32, strict=True)),
                               "repeats": reps}
    return out


def render(res: dict[str, Any]) -> list[str]:
    """Markdown lines for BENCHMARKS.md.

    Parameters
    ----------
    res : dict
        :func:`measure`'s result.

    Returns
    -------
    list of str
        A heading, a table (one row per build) and a note.
    """
    lines = ["### float32 law vs float64 law on the host (tools/bench_f32.py)", "",
             "| build | float64: ns per law evaluation | float32: ns | float32/float64 (median of per-repeat ratios) |",
             "|---|---|---|---|"]
    for name, b in res["builds"].items():
        flags = " ".join(FLAGS[name])
        lines.append(f"| {name} (`{flags}`) | {b['f64_ns']:.1f} | {b['f32_ns']:.1f} | {b['ratio']:.3f} |")
    lines += ["", f"heli_reference + heli_ctrl_step on {res['points']} states of the paper scenario, "
              f"double and float interleaved, {next(iter(res['builds'].values()))['repeats']} repeats, "
              f"{res['machine']}. On this host float and double arithmetic cost the same (SSE); the "
              "difference is the elementary functions: float libm (tanhf, powf) and the generated sin/cos "
              "(generated/heli_trig_f32.c, evaluated in full where glibc's double sin/cos take shortcuts) against "
              "double libm. The gain that matters is on an FPU without double (Cortex-M4F: the target figures).",
              ""]
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: print the Markdown of one measurement."""
    ap = argparse.ArgumentParser(prog="python -m heli_ptc.tools.bench_f32", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 repeats (a smoke test)")
    args = ap.parse_args(argv)
    print("\n".join(render(measure(args.quick))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
