"""tools/lyapunov.py: the measurement of (5.39) runs and is reported (issue 5).

Asserted: the report is produced with every number finite, and the one
property that holds exactly by construction: along the trajectory dV2/dt
equals the cross terms left after inserting the adaptive laws (5.25)-(5.28)
(the cancellation of the last four terms of (5.37)). Whether (5.39) itself
holds, and the decay rate of |x1| near t_p, are findings printed in the
report, not asserted.
"""

from __future__ import annotations

import math
from pathlib import Path

from heli_ptc.tools import lyapunov


def test_lyapunov_report(tmp_path: Path) -> None:
    md, nums = lyapunov.report(tmp_path)
    print("\n" + md)
    assert md.startswith("## The proof's inequality (5.39), measured")
    for k, v in nums.items():
        if isinstance(v, float):
            assert math.isfinite(v), k
    assert nums["gamma_bound"] == 14.0  # min(2*7, 2*10, 2*7, 2*10)
    assert 0.0 < nums["gamma_real"] <= nums["gamma_bound"]
    assert all(0.0 < h <= 1.0 for h in nums["h_star"].values())
    assert 0.0 <= nums["holds_bound"] <= 1.0
    # the exact part of the proof, to finite-difference accuracy
    assert nums["cross_err"] < 1e-4
    out = tmp_path / "lyapunov.md"
    assert lyapunov.main(["--out", str(out)]) == 0 and out.read_text() == md
