"""The run report: every figure, the headline numbers (recomputed from the CSV), the WARNING line."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from heli_ptc.models import scenario, signals
from heli_ptc.tools import reference as R
from heli_ptc.tools import report

FIGURES = ("fig5_3_pitch_tracking.png", "fig5_4_yaw_tracking.png", "fig5_5_pitch_error.png",
           "fig5_6_yaw_error.png", "fig5_7_phi1_hat.png", "fig5_8_phi2_hat.png", "fig5_9_control_inputs.png",
           "fig_rho_hat.png", "fig_motor_voltages.png")
TITLES = ("Figure 5.3: Desired pitch angle tracking with t_p = 10s",
          "Figure 5.4: Desired yaw angle tracking with t_p = 10s",
          "Figure 5.5: Pitch angle tracking error x1(t)", "Figure 5.6: Yaw angle tracking error x3(t)",
          "Figure 5.7: Estimate of Φ̂1", "Figure 5.8: Estimate of Φ̂2",
          "Figure 5.9: Required control inputs u_p(t) and u_y(t)")


def _run(root, tmp_path, overrides, name):
    vec = scenario.load_vectors(root / "scenarios" / "paper.json", overrides)
    csv = R.write_csv(tmp_path / name / "traj.csv", R.reference_rows(vec, decimate=20))
    return vec, csv


@pytest.fixture(scope="module")
def paper_report(root, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rep")
    vec, csv = _run(root, tmp, {"sim.t_end": 11.0}, "paper")
    md = report.write_report(csv, vec, tmp / "paper", {"scenario": "scenarios/paper.json", "sim_wall_s": 1.0,
                                                       "symbolic_max_diff": 0.0})
    return vec, csv, md


def test_report_has_every_figure_and_table(paper_report):
    _vec, _csv, md = paper_report
    text = md.read_text(encoding="utf-8")
    for f in FIGURES:
        p = md.parent / f
        assert p.exists() and p.stat().st_size > 5000, f
        assert f"]({f})" in text
    for title in TITLES:
        assert title in text
    assert "## Headline numbers" in text and "## Readings we had to choose" in text
    for key in ("plant.parameter_set", "psi", "input path", "Phi_hat(0)", "rho_hat(0)", "Xi", "a1*"):
        assert key in text
    assert "`--params seed-table`" in text and "`--phi0 nominal`" in text
    assert "WARNING" not in text  # the default reading stays within the amplifier limits


def test_numbers_agree_with_csv(paper_report):
    vec, csv, md = paper_report
    rows = R.read_csv(csv)
    c = R.COL
    s = report.summary(rows, vec)
    # independent recomputation from the raw columns
    t = rows[:, c["t"]]
    k = np.flatnonzero(t >= 10.0)[0]
    assert s["x1_at_tp"] == abs(rows[k, c["x1"]])
    assert s["x3_max_after_tp"] == np.abs(rows[t >= 10.0, c["x3"]]).max()
    assert s["V_cmd_p_peak"] == np.abs(rows[:, c["V_cmd_p"]]).max()
    assert s["u_y_peak"] == np.abs(rows[:, c["u_y"]]).max()
    assert s["rho1_max"] == rows[:, c["rho1"]].max()
    clip = (np.abs(rows[:, c["V_cmd_p"]]) > 24) | (np.abs(rows[:, c["V_cmd_y"]]) > 15)
    assert s["clip_fraction"] == clip.mean() == 0.0
    # and the report prints them
    text = md.read_text(encoding="utf-8")
    assert f"{math.degrees(s['x1_at_tp']):.4g} deg" in text
    assert f"{s['V_cmd_p_peak']:.4g} V (limit 24)" in text
    assert f"{s['u_p_peak']:.4g} N m" in text
    assert f"{s['h1_peak']:.4g} rad/s vs 10 rad/s" in text
    m = re.search(r"time with the clip active \| ([0-9.]+) %", text)
    assert m and float(m.group(1)) == 0.0
    # tracking is achieved by t_p in the default reading (README, Findings)
    assert s["x1_max_after_tp"] < math.radians(0.01) and s["x3_max_after_tp"] < math.radians(0.01)


@pytest.mark.parametrize("overrides", [{"plant.parameter_set": "seed-table"}, {"estimates.phi0": "nominal"}])
def test_warning_for_limit_violating_readings(root, tmp_path, overrides):
    vec, csv = _run(root, tmp_path, {**overrides, "sim.t_end": 1.0}, "bad")
    md = report.write_report(csv, vec, tmp_path / "bad", {})
    text = md.read_text(encoding="utf-8")
    s = report.summary(R.read_csv(csv), vec)
    assert s["clip_fraction"] > 0.0
    assert "WARNING: this run violates the amplifier limits" in text
    assert f"{100 * s['clip_fraction']:.2f} % of the time" in text
    assert "**(non-default)**" in text


def test_saturation_definition(paper):
    vec = paper
    rows = np.zeros((4, len(signals.CSV_COLUMNS)))
    rows[:, 0] = [0, 1, 2, 3]
    rows[1, R.COL["h1"]] = 0.995 * 10  # |h1|/q1 > 0.99
    rows[2, R.COL["hu_y"]] = -0.98 * 15  # below the level
    s = report.summary(rows, vec)
    assert s["sat_fraction"] == 0.25
    assert math.isnan(s["x1_at_tp"])  # no row at or after t_p


def test_report_reads_parquet_and_uses_the_rows_given(paper_report, tmp_path, monkeypatch):
    """A Parquet trajectory gives the same report numbers as its CSV; ``rows=`` overrides the file's rows."""
    from heli_ptc.tools import outputs

    monkeypatch.setattr(report, "_figures", lambda *a, **k: [])  # the figures: test_report_has_every_figure...
    vec, csv, _ = paper_report
    rows = R.read_csv(csv)
    pq = outputs.write(tmp_path / "traj.parquet", rows[::5], meta={"decimate": 100})
    md = report.write_report(pq, vec, tmp_path / "p", {"summary_rows_note": "all the CSV rows"}, rows=rows)
    text = md.read_text(encoding="utf-8")
    s = report.summary(rows, vec)
    assert f"{s['V_cmd_p_peak']:.4g} V (limit 24)" in text
    assert f"({rows[::5].shape[0]} rows in the file, every 100-th step)" in text
    assert "rows: all the CSV rows" in text
    s5 = report.summary(outputs.read(pq)[0], vec)
    assert s5["V_cmd_p_peak"] == np.abs(rows[::5, R.COL["V_cmd_p"]]).max()
