"""The real-time rig loop ``heli_rig`` and its backends (harness/README-rig.md).

Scenario used for the closed-loop runs: ``scenarios/paper.json`` with
``timing.ts = 0.5`` s and ``rig.run_time_s = 5``. Why ts = 0.5: the chapter's
t_s = 9.9 s holds psi at 100, which a 1 kHz loop with the rig's 20 Hz velocity
filter cannot carry (README, Findings; ``heli_sim --limit`` / ``tests/sampling_oracle.py``
put the limit at t_s = 2.56 s, psi = 1.34, for this scenario over 30 s, less for
longer runs). 0.5 s (psi = 1.05) keeps a margin for the encoder quantisation,
which the smooth analysis leaves out; the 60 s signal tests use ts = 0.

Timing is printed (run pytest with ``-s`` to see it), never asserted.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from heli_ptc.tools import harness

pytestmark = pytest.mark.realtime  # runs heli_rig against the wall clock (tests/xdist_gate.py)

ROOT = Path(__file__).resolve().parent.parent
TARGETS = ("heli_rig", "heli_plant_server", "heli_rig_qdouble")
V_MAX = (24.0, 15.0)
DAC_MAX = 10.0
EXIT_OK, EXIT_FAULT, EXIT_USAGE = 0, 1, 2


@pytest.fixture(scope="module")
def bindir() -> Path:
    """The rig build with the test hooks (``rig-test``: heli_rig, heli_plant_server, heli_rig_qdouble).

    A build directory configured before ``harness/cmake/rig.cmake`` existed
    does not know these targets (an OPTIONAL include of a missing file is not
    a configure dependency): reconfigure it once in that case.
    """
    try:
        return harness.build("rig-test", targets=TARGETS)
    except harness.HarnessBuildError as e:
        if "No rule to make target" not in str(e):
            raise
    bdir = ROOT / "build" / "harness-rig-test"
    subprocess.run(["cmake", "-S", str(ROOT / "harness"), "-B", str(bdir), *harness.CMAKE_ARGS["rig-test"]],
                   check=True, capture_output=True)
    return harness.build("rig-test", targets=TARGETS)


def write_scenario(path: Path, ts: float = 0.5, **rig: object) -> Path:
    """Write the test scenario: paper.json, ts = 0.5 s, rig keys overridden.

    Parameters
    ----------
    path : Path
        File to write.
    ts : float
        ``timing.ts``. The carried freeze time shrinks with the run length
        (rho_hat keeps growing): the 60 s runs use 0 (psi = 1), which the
        start-up gain check accepts with a clean margin (no clip).
    **rig : object
        ``rig.*`` keys (without the prefix).

    Returns
    -------
    Path
        ``path``.
    """
    sc = json.loads((ROOT / "scenarios" / "paper.json").read_text())
    sc["timing"]["ts"] = ts
    # max_overrun_streak: these tests are about tracking and safe stops, not timing; a loaded
    # 2-core CI machine can miss ten 1 ms deadlines in a row (the overrun fault has its own test).
    sc["rig"] = {"run_time_s": 5.0, "max_overrun_streak": 1000, **rig}
    path.write_text(json.dumps(sc, indent=1))
    return path


@pytest.fixture()
def scenario(tmp_path: Path) -> Path:
    """The closed-loop test scenario in a temporary file."""
    return write_scenario(tmp_path / "rig.json")


def read_log(path: Path) -> np.ndarray:
    """Read a heli_rig CSV log as a structured array (column names from the header)."""
    return np.genfromtxt(path, delimiter=",", names=True)


def read_stats(log: Path) -> dict:
    """The statistics sidecar ``<log>.stats.json``."""
    return json.loads(Path(str(log) + ".stats.json").read_text())


def report_timing(label: str, st: dict) -> None:
    """Print the timing statistics of one run (reported, not asserted)."""
    print(f"\n[{label}] period {st['period_s'] * 1e3:g} ms, {st['periods']} periods, wake-up latency "
          f"p50 {st['latency_p50_s'] * 1e6:.0f} us, p99 {st['latency_p99_s'] * 1e6:.0f} us, "
          f"max {st['latency_max_s'] * 1e6:.0f} us; overruns {st['overruns']} (streak {st['overrun_streak_max']}); "
          f"heli_law_step max {st['ctrl_max_s'] * 1e6:.1f} us mean {st['ctrl_mean_s'] * 1e6:.2f} us; "
          f"read max {st['read_max_s'] * 1e6:.0f} us; lost {st['io_lost']}")


def assert_safe_end(d: np.ndarray, st: dict) -> None:
    """The last row is the safe-stop write of 0 V, and every write was within the limits."""
    assert d["row_kind"][-1] == 1, "the last logged write must be the safe stop"
    assert d["dac_p"][-1] == 0.0 and d["dac_y"][-1] == 0.0
    assert d["V_p"][-1] == 0.0 and d["V_y"][-1] == 0.0
    assert st["last_dac"] == [0.0, 0.0]
    assert st["safe_stop_rc"] == 0
    assert np.count_nonzero(d["row_kind"] == 1) == 1
    c = d[d["row_kind"] == 0]
    assert np.all(np.abs(c["V_p"]) <= V_MAX[0]) and np.all(np.abs(c["V_y"]) <= V_MAX[1])
    assert np.all(np.abs(c["dac_p"]) <= DAC_MAX) and np.all(np.abs(c["dac_y"]) <= DAC_MAX)
    # what was written is law.v divided by the cable gains (5, 3)
    np.testing.assert_allclose(c["dac_p"] * 5.0, c["V_p"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c["dac_y"] * 3.0, c["V_y"], rtol=1e-12, atol=1e-12)


def assert_tracks(d: np.ndarray) -> None:
    """Tracking at the end of a 5 s run: errors small and shrinking."""
    c = d[d["row_kind"] == 0]
    assert c["t"][-1] > 4.9
    end = c["t"] > c["t"][-1] - 0.5
    early = (c["t"] > 0.9) & (c["t"] < 1.1)
    x1_end = np.degrees(np.abs(c["x1"][end])).max()
    x3_end = np.degrees(np.abs(c["x3"][end])).max()
    # from -20 deg / +12 deg initial errors (sim: -20 + 15 sin, 12 - 10 sin) to a few degrees
    assert x1_end < 4.0, f"pitch error {x1_end:.2f} deg at the end"
    assert x3_end < 1.0, f"yaw error {x3_end:.2f} deg at the end"
    assert x1_end < np.degrees(np.abs(c["x1"][early])).max()
    assert np.all(np.isfinite(c["V_p"])) and np.all(np.isfinite(c["theta"]))


def run(cmd: list[str], timeout: float = 60.0, env: dict | None = None) -> subprocess.CompletedProcess[str]:
    """Run a program, capture its output."""
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


#: The plant server's watchdog for tests that are not about it: 2000 periods (2 s at 1 kHz). A loaded
#: 2-core CI machine can stall even a SCHED_FIFO rig for 10 ms (the default, like the Quanser card's),
#: which ends the run; tests/test_rig_signals.py tests the watchdog at its default.
TEST_WATCHDOG = ("--watchdog-periods", "2000")


def start_server(bindir: Path, scenario: Path, *extra: str, **popen: object) -> tuple[subprocess.Popen[str], int]:
    """Start heli_plant_server on a free loopback port; return the process and the port.

    Unless ``extra`` sets ``--watchdog-periods``, the server gets the generous :data:`TEST_WATCHDOG`.
    """
    wd = () if "--watchdog-periods" in extra else TEST_WATCHDOG
    p = subprocess.Popen([str(bindir / "heli_plant_server"), str(scenario), "--port", "0", *wd, *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)
    line = p.stdout.readline()
    m = re.search(r"127\.0\.0\.1:(\d+)", line)
    assert m, f"server did not start: {line!r} {p.stderr.read() if p.poll() is not None else ''}"
    return p, int(m.group(1))


def wait_for_rows(log: Path, proc: subprocess.Popen[str], rows: int = 100, limit_s: float = 60.0) -> None:
    """Wait until the loop has logged some periods (a signal then hits the loop, not the start-up)."""
    t_end = time.monotonic() + limit_s
    while time.monotonic() < t_end and proc.poll() is None:
        if log.exists() and log.read_bytes().count(b"\n") > rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"heli_rig logged fewer than {rows} rows in {limit_s} s (exit {proc.poll()})")


# ------------------------------------------------------------------ closed loop

def test_sim_backend_tracks_5s(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    log = tmp_path / "sim.csv"
    r = run([str(bindir / "heli_rig"), str(scenario), "--log", str(log)])
    assert r.returncode == EXIT_OK, r.stderr
    d, st = read_log(log), read_stats(log)
    report_timing("sim", st)
    assert st["cause"] == "run_time"
    assert st["periods"] + st["overruns"] >= 4990  # every period either ran or was counted missed
    assert st["log_dropped"] == 0 and st["log_rows"] == len(d)
    assert_safe_end(d, st)
    assert_tracks(d)


def test_udp_backend_tracks_5s(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    srv, port = start_server(bindir, scenario, "--once")
    try:
        log = tmp_path / "udp.csv"
        r = run([str(bindir / "heli_rig"), str(scenario), "--backend", "udp", "--udp-port", str(port),
                 "--log", str(log)])
        assert r.returncode == EXIT_OK, r.stderr
        out, err = srv.communicate(timeout=10)
        assert srv.returncode == 0
    finally:
        if srv.poll() is None:
            srv.kill()
            srv.wait()
    d, st = read_log(log), read_stats(log)
    report_timing("udp", st)
    # a non-realtime server on a loaded machine may miss the 5 ms reply timeout now and then: counted, held
    assert st["cause"] == "run_time" and st["io_bad"] == 0
    assert st["io_lost"] < 0.01 * st["periods"] and st["io_lost_streak_max"] < 5
    assert_safe_end(d, st)
    assert_tracks(d)
    # the server saw the safe stop as the last volts packet
    assert "last DAC volts 0 0" in err


def test_encoder_and_velocity_filter_in_the_log(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """theta/psi are count * sign * 2 pi/N (+ rest angle); the rates are the Tustin filter of those,
    stepped through skipped periods with the angle interpolated (a stall from period 300 on forces them)."""
    log = tmp_path / "s.csv"
    r = run([str(bindir / "heli_rig"), str(scenario), "--log", str(log), "--run-time", "0.5"],
            env={"HELI_RIG_INJECT_STALL": "300:3"})  # TEST HOOK: 3 ms of work per 1 ms period from 300 on
    assert r.returncode == EXIT_OK, r.stderr
    c = read_log(log)
    c = c[c["row_kind"] == 0]
    theta_rest = math.radians(-40.5)
    np.testing.assert_allclose(c["theta"], c["count_p"] * -2 * math.pi / 4096 + theta_rest, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c["psi"], c["count_y"] * 2 * math.pi / 8192, rtol=0, atol=1e-12)
    # quantisation of the simulated encoder: the initial angles round to the nearest count
    assert c["count_p"][0] == round((math.radians(-20) - theta_rest) / (-2 * math.pi / 4096))
    assert c["count_y"][0] == round(math.radians(12) / (2 * math.pi / 8192))
    # velocity filter: starts at rest without a transient, equals an independent evaluation
    assert c["theta_dot"][0] == 0.0 and c["psi_dot"][0] == 0.0
    from sampling_oracle import velfilt_coefficients

    # A skipped period (overrun) is stepped with the angle interpolated between the two readings
    # (heli_rig_sense), so the independent evaluation does the same and always applies.
    periods = np.rint(c["t"] * 1000).astype(int)
    assert np.max(np.diff(periods)) > 1  # the stall did skip periods
    b0, b2, a1, a2 = velfilt_coefficients(2 * math.pi * 20, 0.85, 1e-3)
    for col, rate in (("theta", "theta_dot"), ("psi", "psi_dot")):
        x = c[col]
        s1 = s2 = b2 * x[0]
        y = np.empty_like(x)
        for i, xi in enumerate(x):
            gap = periods[i] - periods[i - 1] if i else 1
            for j in range(1, gap):  # the skipped periods
                xj = x[i - 1] + (j / gap) * (xi - x[i - 1])
                yj = b0 * xj + s1
                s1, s2 = -a1 * yj + s2, b2 * xj - a2 * yj
            y[i] = b0 * xi + s1
            s1, s2 = -a1 * y[i] + s2, b2 * xi - a2 * y[i]
        np.testing.assert_allclose(c[rate], y, rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------ safe stops

def test_killing_the_plant_server_makes_a_safe_stop(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    srv, port = start_server(bindir, scenario)
    log = tmp_path / "kill.csv"
    rig = subprocess.Popen([str(bindir / "heli_rig"), str(scenario), "--backend", "udp", "--udp-port", str(port),
                            "--log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.5)
        srv.send_signal(signal.SIGKILL)
        srv.wait()
        _, err = rig.communicate(timeout=30)
    finally:
        for p in (srv, rig):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert rig.returncode == EXIT_FAULT, err
    assert "lost in a row" in err
    d, st = read_log(log), read_stats(log)
    assert st["cause"] == "io" and st["io_lost"] >= 5
    assert 1.0 < d["t"][-1] < 4.0
    assert_safe_end(d, st)


def test_sigint_makes_a_safe_stop_and_flushes_the_log(bindir: Path, tmp_path: Path) -> None:
    scenario = write_scenario(tmp_path / "long.json", ts=0.0, run_time_s=60.0)
    log = tmp_path / "int.csv"
    rig = subprocess.Popen([str(bindir / "heli_rig"), str(scenario), "--log", str(log)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_rows(log, rig, rows=600)
        rig.send_signal(signal.SIGINT)
        _, err = rig.communicate(timeout=20)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.wait()
    assert rig.returncode == 128 + signal.SIGINT, err  # documented: 128 + signal number
    assert "stopped by signal 2" in err
    d, st = read_log(log), read_stats(log)
    assert st["cause"] == "signal" and st["signal"] == signal.SIGINT
    assert st["log_rows"] == len(d) and st["log_dropped"] == 0
    assert 0.5 < d["t"][-1] < 10.0
    assert_safe_end(d, st)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_sighup_make_a_safe_stop(bindir: Path, tmp_path: Path, sig: int) -> None:
    scenario = write_scenario(tmp_path / "long.json", ts=0.0, run_time_s=60.0)
    log = tmp_path / "term.csv"
    rig = subprocess.Popen([str(bindir / "heli_rig"), str(scenario), "--log", str(log)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_rows(log, rig)
        rig.send_signal(sig)
        rig.communicate(timeout=20)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.wait()
    assert rig.returncode == 128 + sig
    assert_safe_end(read_log(log), read_stats(log))


def test_nan_reading_makes_a_safe_stop(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    log = tmp_path / "nan.csv"
    r = run([str(bindir / "heli_rig"), str(scenario), "--log", str(log), "--inject-nan", "700"])
    assert r.returncode == EXIT_FAULT
    assert "non-finite" in r.stderr
    d, st = read_log(log), read_stats(log)
    assert st["cause"] == "nonfinite"
    c = d[d["row_kind"] == 0]
    assert c["t"][-1] < 0.7 and np.all(np.isfinite(c["V_p"]))  # nothing computed from the NaN was written
    assert math.isnan(d["theta"][-1])
    assert_safe_end(d, st)


def test_angle_limit_makes_a_safe_stop(bindir: Path, tmp_path: Path) -> None:
    scenario = write_scenario(tmp_path / "lim.json", theta_limit_deg=10.0)  # starts at -20 deg
    log = tmp_path / "lim.csv"
    r = run([str(bindir / "heli_rig"), str(scenario), "--log", str(log)])
    assert r.returncode == EXIT_FAULT
    d, st = read_log(log), read_stats(log)
    d = np.atleast_1d(d)
    assert st["cause"] == "angle_limit" and len(d) == 1  # stopped before the first write
    assert_safe_end(d, st)


def test_lost_udp_replies_are_counted(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    srv, port = start_server(bindir, scenario, "--once", "--drop-every", "50")
    try:
        log = tmp_path / "drop.csv"
        r = run([str(bindir / "heli_rig"), str(scenario), "--backend", "udp", "--udp-port", str(port),
                 "--log", str(log), "--run-time", "1"])
        assert r.returncode == EXIT_OK, r.stderr
        srv.communicate(timeout=10)
    finally:
        if srv.poll() is None:
            srv.kill()
            srv.wait()
    st = read_stats(log)
    assert 10 <= st["io_lost"] <= 25 and st["io_lost_streak_max"] == 1
    assert_safe_end(read_log(log), st)


def test_udp_without_server_fails_cleanly(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # a port nobody listens on
    r = run([str(bindir / "heli_rig"), str(scenario), "--backend", "udp", "--udp-port", str(port),
             "--log", str(tmp_path / "x.csv")])
    assert r.returncode == EXIT_FAULT
    assert "no plant server answered" in r.stderr


# ------------------------------------------------------- quanser (test double)

OPEN_SEQ = ["hil_open", "hil_set_encoder_quadrature_mode", "hil_set_encoder_counts",
            "hil_set_analog_output_ranges", "hil_write_analog", "hil_watchdog_set_analog_expiration_state",
            "hil_watchdog_start", "hil_task_create_encoder_reader", "hil_task_start"]
CLOSE_SEQ = ["hil_write_analog", "hil_task_stop", "hil_task_delete", "hil_watchdog_stop", "hil_watchdog_clear",
             "hil_close"]


def run_qdouble(bindir: Path, scenario: Path, tmp_path: Path, run_time: float = 0.3,
                **env: str) -> tuple[subprocess.CompletedProcess[str], list[list[str]]]:
    """Run heli_rig_qdouble with the quanser backend; return the result and the double's call log."""
    calls = tmp_path / "hil_calls.log"
    r = run([str(bindir / "heli_rig_qdouble"), str(scenario), "--backend", "quanser", "--run-time", str(run_time),
             "--log", str(tmp_path / "q.csv")], env={"HIL_DOUBLE_LOG": str(calls), **env})
    return r, [ln.split() for ln in calls.read_text().splitlines()]


def names(calls: list[list[str]]) -> list[str]:
    """Function names of a call log."""
    return [c[0] for c in calls]


def test_quanser_call_order(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    r, calls = run_qdouble(bindir, scenario, tmp_path)
    assert r.returncode == EXIT_OK, r.stderr
    assert "gain check from rest at the rest angle (-40.5 deg)" in r.stderr  # where the real rig starts
    n = names(calls)
    assert n[: len(OPEN_SEQ)] == OPEN_SEQ
    assert calls[1][1:] == ["0", "1", "4", "4"]            # 4X quadrature on encoders 0, 1
    assert calls[2][1:] == ["2", "0", "0"]                 # counts zeroed
    assert calls[4][3:] == ["0", "0"]                      # 0 V before the watchdog starts
    assert calls[5][4:] == ["0", "0"]                      # watchdog expiration state 0 V
    assert calls[8][1] == "0" and float(calls[8][2]) == 1000.0  # HARDWARE_CLOCK_0, 1 kHz
    assert n[-len(CLOSE_SEQ):] == CLOSE_SEQ
    assert calls[-len(CLOSE_SEQ)][3:] == ["0", "0"]        # the last write is 0 V
    loop = n[len(OPEN_SEQ): -len(CLOSE_SEQ)]
    assert len(loop) % 3 == 0 and len(loop) // 3 == 300
    assert loop == ["hil_task_read_encoder", "hil_write_analog", "hil_watchdog_reload"] * (len(loop) // 3)
    d = read_log(tmp_path / "q.csv")
    assert_safe_end(d, read_stats(tmp_path / "q.csv"))
    # the double recorded exactly the DAC volts the loop logged
    writes = [c for c in calls if c[0] == "hil_write_analog"][1:-1]
    np.testing.assert_allclose([float(w[3]) for w in writes], d["dac_p"][:-1], rtol=0, atol=0)


def test_quanser_read_error_still_ends_with_0V_then_close(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    r, calls = run_qdouble(bindir, scenario, tmp_path, HIL_DOUBLE_FAIL="hil_task_read_encoder:50")
    assert r.returncode == EXIT_FAULT
    assert "hil_task_read_encoder failed" in r.stderr
    n = names(calls)
    err = n.index("hil_task_read_encoder", n.index("hil_task_start"))
    assert calls[[i for i, c in enumerate(calls) if "ERROR" in c][0]][0] == "hil_task_read_encoder"
    assert n[-len(CLOSE_SEQ):] == CLOSE_SEQ and calls[-len(CLOSE_SEQ)][3:] == ["0", "0"]
    reads = [c for c in calls if c[0] == "hil_task_read_encoder" and "ERROR" not in c]
    assert len(reads) == 50 and err >= 0  # the 50th read failed, no read after it
    assert read_stats(tmp_path / "q.csv")["cause"] == "io"


def test_quanser_open_error_tears_down(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    r, calls = run_qdouble(bindir, scenario, tmp_path, HIL_DOUBLE_FAIL="hil_task_start:1")
    assert r.returncode == EXIT_FAULT and "hil_task_start failed" in r.stderr
    n = names(calls)
    assert n == OPEN_SEQ + ["hil_task_start", "hil_write_analog", "hil_task_delete", "hil_watchdog_stop",
                            "hil_watchdog_clear", "hil_close"]
    assert calls[-5][3:] == ["0", "0"]
    assert "hil_task_read_encoder" not in n and "hil_task_stop" not in n


def test_quanser_watchdog_expiry_is_a_fault(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    r, calls = run_qdouble(bindir, scenario, tmp_path, HIL_DOUBLE_EXPIRE="20")
    assert r.returncode == EXIT_FAULT and "watchdog expired" in r.stderr
    assert names(calls)[-len(CLOSE_SEQ):] == CLOSE_SEQ


def test_quanser_failed_0V_write_leaves_the_watchdog_to_expire(bindir: Path, scenario: Path,
                                                               tmp_path: Path) -> None:
    """The safe-stop 0 V write fails (all 3 attempts): exit 1, never 'success'; the watchdog is not stopped or
    cleared, so its 0 V expiration state takes over; the log does not claim 0 V."""
    # writes: 1 at open, 300 in the loop (0.3 s at 1 kHz); the 302nd and every later one fail
    r, calls = run_qdouble(bindir, scenario, tmp_path, HIL_DOUBLE_FAIL="hil_write_analog:302")
    assert r.returncode == EXIT_FAULT, r.stderr
    assert "THE 0 V WRITE FAILED; the hardware watchdog is left to expire to 0 V" in r.stderr
    assert "then the 0 V write failed: quanser: hil_write_analog (safe stop, 3 attempts) failed" in r.stderr
    n = names(calls)
    first_fail = next(i for i, c in enumerate(calls) if c[0] == "hil_write_analog" and "ERROR" in c)
    tail = n[first_fail:]
    assert sum(1 for c in calls[first_fail:] if c[0] == "hil_write_analog" and "ERROR" in c) == 3  # retried
    assert "hil_watchdog_stop" not in tail and "hil_watchdog_clear" not in tail
    assert tail[-1] == "hil_close"
    # the card is closed only after the watchdog (timeout 10 periods, at least 10 ms) has expired
    wd_timeout = float(next(c for c in calls if c[0] == "hil_watchdog_start")[1])
    assert float(calls[-1][1]) >= 2 * wd_timeout  # the backend waits twice the timeout (+10 ms)
    st = read_stats(tmp_path / "q.csv")
    assert st["cause"] == "io"
    assert st["last_dac"] != [0.0, 0.0]
    d = read_log(tmp_path / "q.csv")
    assert d["row_kind"][-1] == 1 and math.isnan(d["V_p"][-1])


def test_plain_rig_build_has_no_quanser_backend(bindir: Path, scenario: Path) -> None:
    if "QUANSER_SDK_DIR:PATH=/" in (bindir / "CMakeCache.txt").read_text():
        pytest.skip("this build has the Quanser SDK")
    r = run([str(bindir / "heli_rig"), str(scenario), "--backend", "quanser"])
    assert r.returncode == EXIT_USAGE
    assert "not compiled in" in r.stderr


# ------------------------------------------------------------ bad configurations

BAD_JSON = [
    ("missing.json", None, "missing"),
    ("syntax.json", "{ not json", "syntax"),
    ("rate.json", {"rig": {"sample_rate_hz": 5.0}}, "rig.sample_rate_hz"),
    ("sign.json", {"rig": {"enc_sign_p": 0.5}}, "enc_sign_p"),
    ("backend.json", {"rig": {"backend": "serial"}}, "rig.backend"),
    ("port.json", {"rig": {"udp_port": 80}}, "rig.udp_port"),
]


@pytest.mark.parametrize(("fname", "patch", "expect"), BAD_JSON)
def test_bad_config_files(bindir: Path, tmp_path: Path, fname: str, patch: object, expect: str) -> None:
    path = tmp_path / fname
    if isinstance(patch, str):
        path.write_text(patch)
    elif isinstance(patch, dict):
        sc = json.loads((ROOT / "scenarios" / "paper.json").read_text())
        sc.update(patch)
        path.write_text(json.dumps(sc))
    r = run([str(bindir / "heli_rig"), str(path), "--log", str(tmp_path / "x.csv")])
    assert r.returncode == EXIT_USAGE, r.stderr
    assert r.stderr.startswith("heli_rig: ") and len(r.stderr.splitlines()) >= 1
    if expect not in ("missing", "syntax"):
        assert expect in r.stderr
    assert not (tmp_path / "x.csv").exists()  # nothing started


@pytest.mark.parametrize("args", [[], ["--backend", "serial"], ["--run-time", "-1"], ["--run-time", "abc"],
                                  ["--inject-nan", "x"], ["--udp-port", "0"], ["--bogus"]])
def test_bad_command_lines(bindir: Path, scenario: Path, args: list[str]) -> None:
    cmd = [str(bindir / "heli_rig")] + ([str(scenario)] if args else []) + args
    r = run(cmd)
    assert r.returncode == EXIT_USAGE
    assert "heli_rig" in r.stderr or "usage" in r.stderr


def test_plant_server_bad_config(bindir: Path, tmp_path: Path) -> None:
    r = run([str(bindir / "heli_plant_server"), str(tmp_path / "none.json")])
    assert r.returncode == 2 and "heli_plant_server:" in r.stderr
