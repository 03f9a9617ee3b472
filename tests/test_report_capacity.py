"""The report's "what the rig can carry, per estimator" section (tools/report.py) on given rows (no simulation).

The demo's own run of it: tests/test_cli_exit_codes.py (``demo --quick``) and tests/test_cli.py (the whole demo).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from heli_ptc.models import scenario
from heli_ptc.tools import heli, report


@pytest.fixture(scope="module")
def vec(root):
    return scenario.load_vectors(root / "scenarios" / "paper.json")


def test_error_trace_keeps_the_peak_of_every_bin() -> None:
    t = np.arange(0.0, 1.0, 0.001)
    e = np.zeros_like(t)
    e[123], e[777] = -3.0, 2.0
    tb, eb = heli.error_trace(t, e, bin_s=0.05)
    assert len(tb) == len(eb) == 20 and tb[0] == 0.0
    assert eb[2] == 3.0 and eb[15] == 2.0 and sum(eb) == 5.0


def _lim(sensing: str, rate: float, ts: float, psi: float) -> dict:
    return {"sensing": sensing, "rate_hz": rate, "ts_max": ts, "psi_max": psi, "ts_unstable": ts + 0.01}


def test_section_has_a_column_per_estimator_and_a_row_per_run(vec, tmp_path) -> None:
    lim = [_lim("ideal", 1000.0, 9.396, 16.55), _lim("filter", 1000.0, 2.56, 1.344),
           _lim("kalman", 1000.0, 9.39, 16.4),
           {"sensing": "filter", "rate_hz": 250.0, "ts_max": 0.0, "psi_max": 1.0, "ts_unstable": 0.0}]
    trace = ([0.0, 5.0, 10.0], [20.0, 1.0, 0.05])
    rr = [{"mode": "continuous", "estimator": "-", "ts": 9.2, "noise_counts": 0.0, "rate_hz": math.nan, "rc": 0,
           "e_theta_deg": 0.018, "e_psi_deg": 0.001, "V_p_peak": 16.1, "V_y_peak": 11.8, "clip_fraction": 0.0,
           "dV_median": math.nan, "wall_s": 0.5, "trace": trace},
          {"mode": "rig", "estimator": "kalman", "ts": 9.2, "noise_counts": 0.5, "rate_hz": 1000.0, "rc": 0,
           "e_theta_deg": 0.0646, "e_psi_deg": 0.0221, "V_p_peak": 16.1, "V_y_peak": 11.8, "clip_fraction": 0.0,
           "dV_median": 0.64, "wall_s": 0.9, "trace": trace},
          {"mode": "rig", "estimator": "filter", "ts": 9.2, "noise_counts": 0.0, "rate_hz": 1000.0, "rc": 2,
           "wall_s": 0.1}]
    text = "\n".join(report.rig_capacity_section({"psi_limits": lim, "rig_realistic": rr}, vec, tmp_path))
    assert "## What the rig can carry, per estimator" in text
    assert ("| rate (Hz) | ideal sensing: t_s max (s) | psi max | velocity filter: t_s max (s) | psi max | "
            "Kalman estimator: t_s max (s) | psi max | configured psi (100) / filter limit |") in text
    assert "| 1000 | 9.396 | 16.55 | 2.560 | 1.344 | 9.390 | 16.4 | 74.4 |" in text
    assert "| 250 | - | - | none (not even t_s = 0) | - | - | - | - |" in text
    assert "| rig kalman 1000 Hz | 9.200 | 0.5 | 0.0646 | 0.0221 | 16.1, 11.8 | 0.00 % | 0.64 | 0.90 |" in text
    assert "| rig filter 1000 Hz | 9.200 | 0 | exit 2 |" in text
    assert "(fig_rig_capacity_pitch_error.png)" in text and (tmp_path / "fig_rig_capacity_pitch_error.png").exists()


def test_section_shows_the_delay_columns_and_rows(vec, tmp_path) -> None:
    """Rows with delay_samples = 1 get columns of their own (after the undelayed ones); a delayed rig-realistic
    run is named so."""
    lim = [_lim("filter", 1000.0, 2.56, 1.344), _lim("kalman", 1000.0, 9.42, 17.23),
           {**_lim("kalman", 1000.0, 8.722, 7.826), "delay_samples": 1},
           {**_lim("filter", 1000.0, 0.723, 1.078), "delay_samples": 1}]
    rr = [{"mode": "rig", "estimator": "kalman", "delay_samples": 1, "ts": 8.5, "noise_counts": 0.0,
           "rate_hz": 1000.0, "rc": 0, "e_theta_deg": 0.07, "e_psi_deg": 0.02, "V_p_peak": 16.0, "V_y_peak": 11.0,
           "clip_fraction": 0.0, "dV_median": 0.2, "wall_s": 1.0}]
    text = "\n".join(report.rig_capacity_section({"psi_limits": lim, "rig_realistic": rr}, vec, None))
    assert ("| rate (Hz) | velocity filter: t_s max (s) | psi max | Kalman estimator: t_s max (s) | psi max | "
            "velocity filter, delay 1: t_s max (s) | psi max | Kalman estimator, delay 1: t_s max (s) | psi max | "
            "configured psi (100) / filter limit |") in text
    assert "| 1000 | 2.560 | 1.344 | 9.420 | 17.23 | 0.723 | 1.078 | 8.722 | 7.826 | 74.4 |" in text
    assert "`rig.delay_samples = 1`" in text
    assert "| rig kalman 1000 Hz delay 1 | 8.500 | 0 | 0.07 | 0.02 |" in text
