"""Benchmark of ``heli sweep`` (issue 15's goals): lines for BENCHMARKS.md.

On the paper scenario (30 s, continuous mode, RODAS5P at rtol 5e-8 / atol 5e-10: the loosest
tolerance that keeps the state within 1e-8 of Radau at rtol 1e-12 on the 10 ms grid, tools/bench_sim.py,
and about 19x faster than RK4 there) with the plant, the initial state and the reference amplitudes
varied as in ``scenarios/sweeps/paper.json`` (Sobol, seed 1), measured side by side in one run:

* the local process pool with 2 workers: runs per core-minute (runs / (wall time x workers));
* a Dask ``LocalCluster`` with 1 and with 2 worker processes (one thread each) on the same runs:
  the speed-up of 2 over 1 (goal >= 1.7x) and the Dask table equal to the local one row by row;
* the per-run overhead (scheduling, result collection): wall time x workers minus the runs' own
  compute time (conversion, simulation, metrics, timed inside the workers), per run, against the
  median run (goal <= 10 %). The Dask workers are started and warmed up (libraries loaded, one
  run) before the clock starts; the local pool's processes start inside its wall time.

The machine's load average is printed with the numbers: on a shared machine the speed-up and the
overhead measure the other jobs too. ``lines()`` is what tools/bench.py appends to BENCHMARKS.md;
``python -m heli_ptc.tools.bench_sweep [--runs N] [--quick]`` prints them (the goal: ``--runs 10000``
on an idle machine, about 10-20 minutes; ``--quick``: 16 runs of 3 s, a smoke test).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from heli_ptc import ROOT

SPEC = ROOT / "scenarios" / "sweeps" / "paper.json"


def _spec(runs: int, quick: bool) -> Any:
    from heli_ptc.tools import sweep

    doc = json.loads(SPEC.read_text())
    doc["scenario"] = str(SPEC.parent / doc["scenario"])
    doc["runs"] = runs
    if quick:
        doc["set"] = {"sim.t_end": 3.0, "timing.tp": 2.0, "timing.ts": 1.9}
    return sweep.parse_spec(doc, str(SPEC))


def _equal(a: Any, b: Any) -> bool:
    ra, rb = a.to_pylist(), b.to_pylist()
    if len(ra) != len(rb):
        return False
    for x, y in zip(ra, rb, strict=True):
        for k in x:
            if not (x[k] == y[k] or (isinstance(x[k], float) and math.isnan(x[k]) and math.isnan(y[k]))):
                return False
    return True


def measure(runs: int = 10000, quick: bool = False) -> dict[str, Any]:
    """Run the three sweeps side by side and return the numbers.

    Parameters
    ----------
    runs : int
        Runs of each sweep.
    quick : bool
        3 s runs (a smoke test) instead of the 30 s paper scenario.

    Returns
    -------
    dict
        Wall times, compute times, rows, load averages.
    """
    from distributed import Client, LocalCluster
    from heli_ptc.tools import sweep

    spec = _spec(runs, quick)
    out: dict[str, Any] = {"runs": runs, "quick": quick, "load_before": os.getloadavg()}
    loc = sweep.run_sweep(spec, workers=2, progress=False)
    out["local"] = loc
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as client:
            # the workers up, their libraries loaded and one run done before the clock starts
            client.run(sweep.run_chunk, asdict(spec), [(0, sweep.samples(spec)[0])], sweep.prepare(spec))
            out[f"dask{n}"] = sweep.run_sweep(spec, scheduler=client, progress=False)
    out["load_after"] = os.getloadavg()
    out["equal"] = _equal(out["dask2"].table, loc.table) and _equal(out["dask1"].table, loc.table)
    return out


def lines(runs: int = 10000, quick: bool = False) -> list[str]:
    """BENCHMARKS.md lines of :func:`measure`.

    Parameters
    ----------
    runs : int
        Runs of each sweep.
    quick : bool
        Smoke test.

    Returns
    -------
    list of str
        Markdown lines.
    """
    m = measure(runs, quick)
    loc, d1, d2 = m["local"], m["dask1"], m["dask2"]

    def per_core_min(r: Any) -> float:
        return 60.0 * r.table.num_rows / (r.wall_s * r.workers)

    def overhead(r: Any) -> tuple[float, float]:
        per_run = (r.wall_s * r.workers - float(np.sum(r.compute_s))) / r.table.num_rows
        return per_run, per_run / float(np.median(r.compute_s))

    speed = d1.wall_s / d2.wall_s
    causes = {c: loc.table.column("stop_cause").to_pylist().count(c) for c in set(loc.table.column("stop_cause")
                                                                                 .to_pylist())}
    what = "3 s runs (--quick smoke test)" if quick else "the paper scenario, 30 s"
    L = [f"## heli sweep ({m['runs']} runs of {what}; tools/bench_sweep.py)", "",
         f"Continuous mode in-process (sim_api.simulate), rodas5p rtol 5e-8 / atol 5e-10, metrics on the 10 ms grid; "
         f"the plant, initial state and reference amplitudes varied as in `scenarios/sweeps/paper.json`. "
         f"Load average (1, 5, 15 min) before {tuple(round(x, 1) for x in m['load_before'])}, after "
         f"{tuple(round(x, 1) for x in m['load_after'])} on {os.cpu_count()} cores: "
         + ("a shared, loaded machine: the speed-up and the overhead measure the other jobs too."
            if m["load_before"][0] > 1.0 else "an idle machine."), "",
         "| run | wall s | workers | runs per core-minute | median run ms | overhead per run ms (vs median run) |",
         "|---|---|---|---|---|---|"]
    for name, r in (("local process pool", loc), ("Dask LocalCluster, 1 worker", d1), ("Dask LocalCluster, 2 workers",
                                                                                        d2)):
        ov, frac = overhead(r)
        L.append(f"| {name} | {r.wall_s:.1f} | {r.workers} | {per_core_min(r):.0f} | "
                 f"{1e3 * float(np.median(r.compute_s)):.1f} | {1e3 * ov:.2f} ({100 * frac:.1f} %) |")
    ov2 = overhead(d2)[1]
    L += ["",
          f"- Dask 2 workers over 1: **{speed:.2f}x** (goal >= 1.7x: {'met' if speed >= 1.7 else 'NOT met'}).",
          f"- Dask tables (1 and 2 workers) equal to the local table row by row: **{m['equal']}**.",
          f"- Overhead per run on Dask, 2 workers: {100 * ov2:.1f} % of the median run (goal <= 10 %: "
          f"{'met' if ov2 <= 0.10 else 'NOT met'}); local pool: {100 * overhead(loc)[1]:.1f} %.",
          "- Stop causes (local): " + ", ".join(f"{c} {k}" for c, k in sorted(causes.items())) + ".", ""]
    return L


def main(argv: list[str] | None = None) -> int:
    """Print the lines (``--out FILE`` also writes them)."""
    ap = argparse.ArgumentParser(prog="python -m heli_ptc.tools.bench_sweep", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=None, help="runs of each sweep (default 10000; --quick 16)")
    ap.add_argument("--quick", action="store_true", help="16 runs of 3 s (smoke test)")
    ap.add_argument("--out", help="also write the lines to this file")
    a = ap.parse_args(argv)
    runs = a.runs if a.runs is not None else (16 if a.quick else 10000)
    if runs < 2:
        ap.error(f"--runs: expected >= 2, got {runs}")
    t0 = time.perf_counter()
    text = "\n".join(lines(runs, a.quick)) + f"\n(measured in {time.perf_counter() - t0:.0f} s)\n"
    print(text, end="")
    if a.out:
        Path(a.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
