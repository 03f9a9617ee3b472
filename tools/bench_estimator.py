"""The estimator step's time in the rig loop, per estimator: ``python -m heli_ptc.tools.bench_estimator``.

``heli_rig`` (rig build, ``-O2``) runs the paper scenario against its in-process ``sim`` backend at
1 kHz, once with ``rig.estimator = "kalman"`` (t_s = 9 s, the freeze time the Kalman estimator's gain
check carries) and once with the velocity filter (t_s = 0.7 s, scenarios/rig.json's), alternating
(ABAB) for ``repeats`` pairs. heli_rig times the estimator inside its own period (``est_mean_s`` of
``<log>.stats.json``: ``heli_rig_sense``, counts to the state, plus ``heli_rig_written``, the
Kalman prediction from the volts written) and the law alone (``ctrl_mean_s``). Reported: the median
over the runs of each mean, and of the per-pair ratio kalman / filter. Issue 12's goal: the
estimator step <= 2 us mean on this machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from heli_ptc import ROOT

SCENARIO = ROOT / "scenarios" / "paper.json"
#: Per estimator: the freeze time of its run (carried by its gain check at 1 kHz).
RUNS: tuple[tuple[str, float], ...] = (("kalman", 9.0), ("filter", 0.7))
GOAL_US = 2.0


def _scenario(tmp: Path, estimator: str, ts: float) -> Path:
    sc = json.loads(SCENARIO.read_text())
    sc.setdefault("rig", {}).update({"estimator": estimator, "backend": "sim", "max_overrun_streak": 100000})
    sc["timing"]["ts"] = ts
    p = tmp / f"bench_{estimator}.json"
    p.write_text(json.dumps(sc))
    return p


def measure(run_time: float = 10.0, repeats: int = 3, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run heli_rig ABAB and collect its estimator and law timings.

    Parameters
    ----------
    run_time : float
        Seconds of each heli_rig run (1 kHz: 1000 periods a second).
    repeats : int
        Pairs of runs.
    log : callable
        Progress printer.

    Returns
    -------
    dict
        ``est_us`` and ``ctrl_us`` (estimator -> list of per-run means, us), ``periods``
        (estimator -> list), ``ratio`` (per-pair est kalman / est filter), ``run_time``.
    """
    from heli_ptc.tools import harness

    exe = harness.build("rig", targets=("heli_rig",)) / "heli_rig"
    out: dict[str, Any] = {"est_us": {}, "ctrl_us": {}, "periods": {}, "ratio": [], "run_time": run_time}
    with tempfile.TemporaryDirectory(prefix="heli_bench_est_") as td:
        tmp = Path(td)
        scen = {e: _scenario(tmp, e, ts) for e, ts in RUNS}
        for i in range(repeats):
            pair = {}
            for est, _ts in RUNS:
                logp = tmp / f"{est}{i}.csv"
                log(f"heli_rig {est} {run_time:g} s ({i + 1}/{repeats})")
                r = subprocess.run([str(exe), str(scen[est]), "--run-time", f"{run_time:g}", "--log", str(logp)],
                                   capture_output=True, text=True, timeout=run_time * 10 + 120)
                if r.returncode != 0:
                    raise RuntimeError(f"heli_rig {est} exited {r.returncode}: {r.stderr.strip()[-500:]}")
                st = json.loads(Path(str(logp) + ".stats.json").read_text())
                if st["estimator"] != est:
                    raise RuntimeError(f"heli_rig ran {st['estimator']!r}, not {est!r}")
                out["est_us"].setdefault(est, []).append(st["est_mean_s"] * 1e6)
                out["ctrl_us"].setdefault(est, []).append(st["ctrl_mean_s"] * 1e6)
                out["periods"].setdefault(est, []).append(int(st["periods"]))
                pair[est] = st["est_mean_s"]
            out["ratio"].append(pair["kalman"] / pair["filter"])
    return out


def render(m: dict[str, Any]) -> list[str]:
    """The Markdown section of :func:`measure`'s result.

    Parameters
    ----------
    m : dict
        :func:`measure`'s result.

    Returns
    -------
    list of str
        Markdown lines.
    """
    med = statistics.median
    k, f = med(m["est_us"]["kalman"]), med(m["est_us"]["filter"])
    verdict = "met" if k <= GOAL_US else "NOT met"
    lines = ["### Estimator step in the rig loop (issue 12)", "",
             f"heli_rig (rig build) on the paper scenario, in-process sim backend, 1 kHz, {m['run_time']:g} s a run, "
             f"{len(m['ratio'])} ABAB pairs (kalman at t_s = 9 s, filter at t_s = 0.7 s); heli_rig's own per-period "
             "timing (`est_mean_s`: counts to state + the Kalman prediction; `ctrl_mean_s`: heli_law_step); medians "
             "over the runs.", "",
             "| estimator | estimator step mean (us) | law step mean (us) | periods a run |", "|---|---|---|---|"]
    for est, _ts in RUNS:
        lines.append(f"| {est} | {med(m['est_us'][est]):.3f} | {med(m['ctrl_us'][est]):.3f} | "
                     f"{med(m['periods'][est]):.0f} |")
    lines += ["", f"Kalman estimator step: **{k:.3f} us** mean (goal <= {GOAL_US:g} us: {verdict}); "
              f"{med(m['ratio']):.2f}x the velocity filter's ({f:.3f} us), median of the per-pair ratios.", ""]
    return lines


def lines(run_time: float = 10.0, repeats: int = 3) -> list[str]:
    """:func:`render` of :func:`measure` (the section tools/bench.py adds to BENCHMARKS.md).

    Parameters
    ----------
    run_time : float
        Seconds of each heli_rig run.
    repeats : int
        ABAB pairs.

    Returns
    -------
    list of str
        Markdown lines.
    """
    return render(measure(run_time, repeats, log=lambda s: print(f"  {s}", file=sys.stderr)))


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: print the section.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-time", type=float, default=10.0, help="seconds of each heli_rig run (default 10)")
    ap.add_argument("--repeats", type=int, default=3, help="ABAB pairs (default 3)")
    a = ap.parse_args(argv)
    print("\n".join(lines(a.run_time, a.repeats)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
