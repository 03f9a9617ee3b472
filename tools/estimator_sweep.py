"""Seeded +-20 % plant-mismatch sweep of the rig-realistic loop with the state estimator (issue 12).

Runs ``heli_sim --mode rig`` (1 kHz, 0.5-count encoder noise) on scenarios/rig.json with
``rig.estimator = kalman`` at a given t_s, the simulated plant's J_p, J_y, B_p, B_y and K (all four
K_*) each scaled by a factor drawn uniformly from [0.8, 1.2] (seeded), and prints one JSON line per
combination (max ``|x1|``, ``|x3|`` after t_p in deg, the cause if a safe stop fired) and a summary.

    .venv/bin/python -m heli_ptc.tools.estimator_sweep --n 50 --ts 9.0 [--innov-limit 1e6]

The runs pass the gain check of the Kalman estimator (``heli_sim --limit --sensing kalman``) on the
scenario's (nominal) plant; the mismatch is only in the simulated plant (``--plant-scale``).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from heli_ptc.tools import harness

from heli_ptc import ROOT

NAMES = ("J_p", "J_y", "B_p", "B_y", "K")


def main() -> int:
    """Run the sweep; exit 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--ts", type=float, default=9.0)
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--innov-limit", type=float, default=None, help="estimator.innov_limit_counts")
    a = ap.parse_args()
    sim = harness.build("equiv", targets=("heli_sim",)) / "heli_sim"
    d = json.loads((ROOT / "scenarios" / "rig.json").read_text())
    d["rig"]["estimator"] = "kalman"
    d["timing"]["ts"] = a.ts
    if a.innov_limit is not None:
        d["estimator"] = {"innov_limit_counts": a.innov_limit}
    rng = np.random.default_rng(a.seed)
    ok = stopped = 0
    with tempfile.TemporaryDirectory() as tmp:
        scen = Path(tmp) / "s.json"
        scen.write_text(json.dumps(d))
        for i in range(a.n):
            f = rng.uniform(0.8, 1.2, len(NAMES))
            scale = ",".join(f"{n}={x:.6f}" for n, x in zip(NAMES, f, strict=True))
            out = Path(tmp) / "r.csv"
            r = subprocess.run([str(sim), str(scen), "--mode", "rig", "--noise-counts", "0.5",
                                "--seed", str(i + 1), "--plant-scale", scale, "-o", str(out)],
                               capture_output=True, text=True, timeout=600)
            m = re.search(r"safe stop \(([a-z_]+)\)", r.stderr)
            rec: dict[str, object] = {"i": i, "scale": scale, "cause": m.group(1) if m else None}
            if m:
                stopped += 1
            else:
                t = np.genfromtxt(out, delimiter=",", names=True)
                k = t["t"] >= d["timing"]["tp"]
                rec["x1_deg"] = float(np.degrees(np.max(np.abs(t["theta"][k] - t["theta_ref"][k]))))
                rec["x3_deg"] = float(np.degrees(np.max(np.abs(t["psi"][k] - t["psi_ref"][k]))))
                ok += rec["x1_deg"] <= 0.1 and rec["x3_deg"] <= 0.1
            print(json.dumps(rec), flush=True)
    print(json.dumps({"n": a.n, "meeting_0.1_deg": ok, "fraction": ok / a.n, "safe_stops": stopped}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
