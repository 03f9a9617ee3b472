"""Faults injected into the rig loop (issue 5): each one ends in a safe stop.

For every fault: 0 V is the last write (in the log: the single ``row_kind = 1``
row; on the backend side: the plant server's record of the last DAC volts it
received, or the Quanser double's call log), the log is flushed and readable,
the message names the cause, and the exit code is nonzero (1 for a fault,
128 + N for signal N, 2 when nothing was started). The normal end (run time
reached) exits 0 by the documented contract and is checked the same way.

Fault hooks (test hooks only, never for the rig):

* ``heli_plant_server --fault-jump-at K[:DC]`` (encoder jump / out-of-range
  count), ``--stop-answering-at K`` (I/O timeout), ``--die-at K`` (the plant
  process killed at a known period);
* ``heli_rig --inject-nan K`` (non-finite reading);
* ``HELI_RIG_INJECT_STALL=K:MS`` in heli_rig's environment (deadline overrun
  streak);
* the log on ``/dev/full``, under ``/proc`` (read-only), or hitting
  ``RLIMIT_FSIZE`` mid-run (a disk that fills up while the loop runs).

The property tests draw the fault period with Hypothesis (seeded:
``derandomize``, three examples each). No timing is asserted.
"""

from __future__ import annotations

import json
import math
import re
import resource
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import test_rig as tr
from heli_ptc.tools import harness
from hypothesis import given, settings
from hypothesis import strategies as st

pytestmark = pytest.mark.realtime  # runs heli_rig against the wall clock (tests/xdist_gate.py)

T = 1e-3  # rig.sample_rate_hz = 1000 in every scenario below
PROPERTY = settings(max_examples=3, deadline=None, derandomize=True)


@pytest.fixture(scope="module")
def bindir() -> Path:
    """The rig build (heli_rig, heli_plant_server, heli_rig_qdouble)."""
    return harness.build("rig-test", targets=tr.TARGETS)  # the test hooks


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """paper.json with ts = 0.5 s, 1 s run time, non-realtime, generous overrun budget."""
    d = tmp_path_factory.mktemp("faults")
    return tr.write_scenario(d / "rig.json", run_time_s=1.0, lock_memory=False, realtime=False,
                             max_overrun_streak=200)


class Server:
    """heli_plant_server on a free loopback port, stopped (SIGTERM) by :meth:`finish`.

    Parameters
    ----------
    bindir : Path
        Build directory.
    scenario : Path
        Scenario file.
    *hooks : str
        Fault hook options.
    """

    def __init__(self, bindir: Path, scenario: Path, *hooks: str) -> None:
        self.proc, self.port = tr.start_server(bindir, scenario, *hooks)
        self.err = ""

    def finish(self) -> str:
        """Stop the server if it still runs; return its stderr."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, self.err = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, self.err = self.proc.communicate()
        return self.err

    def last_volts(self) -> tuple[float, float] | None:
        """The last DAC volts the server received (its final report), or None."""
        m = re.findall(r"last DAC volts (\S+) (\S+)", self.err)
        return (float(m[-1][0]), float(m[-1][1])) if m else None


def rig_cmd(bindir: Path, scenario: Path, log: Path, *extra: str, port: int | None = None) -> list[str]:
    """Command line of heli_rig (udp backend when a port is given)."""
    cmd = [str(bindir / "heli_rig"), str(scenario), "--log", str(log), "--no-realtime", *extra]
    if port is not None:
        cmd += ["--backend", "udp", "--udp-port", str(port)]
    return cmd


def check_safe_stop(log: Path, cause: str, rc: int, want_rc: int, stderr: str, words: str) -> np.ndarray:
    """The common checks of a safe stop; returns the log rows.

    Parameters
    ----------
    log : Path
        The rig log.
    cause : str
        Expected ``cause`` in the statistics.
    rc, want_rc : int
        Exit code and the expected one.
    stderr : str
        heli_rig's standard error.
    words : str
        Text the message must contain (names the cause).

    Returns
    -------
    ndarray
        The log as a structured array.
    """
    assert rc == want_rc, stderr[-2000:]
    assert words in stderr, stderr[-2000:]
    assert f"safe stop (0 V written): {cause}" in stderr
    d = np.atleast_1d(tr.read_log(log))
    stats = tr.read_stats(log)
    assert stats["cause"] == cause
    assert stats["log_rows"] == len(d) and stats["log_dropped"] == 0  # flushed: every row is in the file
    tr.assert_safe_end(d, stats)
    return d


def run_udp(bindir: Path, scenario: Path, log: Path, hooks: tuple[str, ...] = (), extra: tuple[str, ...] = (),
            **kw: object) -> tuple[subprocess.CompletedProcess[str], Server]:
    """Run heli_rig against a plant server with fault hooks; the server is stopped afterwards."""
    srv = Server(bindir, scenario, *hooks)
    try:
        r = subprocess.run(rig_cmd(bindir, scenario, log, *extra, port=srv.port), capture_output=True, text=True,
                           timeout=60, **kw)
    finally:
        srv.finish()
    return r, srv


# --------------------------------------------------------------- encoder faults

@PROPERTY
@given(k=st.integers(min_value=20, max_value=900))
def test_encoder_jump_makes_a_safe_stop(bindir: Path, scenario: Path, tmp_path_factory: pytest.TempPathFactory,
                                        k: int) -> None:
    """A 200-count pitch step (17.6 deg in 1 ms) at a random period is detected in that period."""
    log = tmp_path_factory.mktemp("jump") / "j.csv"
    r, srv = run_udp(bindir, scenario, log, ("--fault-jump-at", f"{k}:200"))
    d = check_safe_stop(log, "encoder_jump", r.returncode, 1, r.stderr, "encoder jump")
    c = d[d["row_kind"] == 0]
    # the jumped reading was never used: the last control period is before k
    assert c["t"][-1] < k * T + 1e-9
    assert np.all(np.abs(np.diff(c["count_p"])) < 50)
    assert srv.last_volts() == (0.0, 0.0)


def test_out_of_range_count_makes_a_safe_stop(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """A count at the end of the int32 range (a corrupted reading) stops the loop before it is used."""
    log = tmp_path / "oor.csv"
    r, srv = run_udp(bindir, scenario, log, ("--fault-jump-at", f"300:{2**31}"))
    d = check_safe_stop(log, "encoder_jump", r.returncode, 1, r.stderr, "-> 214748")
    assert np.all(np.isfinite(d["V_p"][:-1]))
    assert srv.last_volts() == (0.0, 0.0)


def test_small_steps_are_not_a_jump(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """A 3-count step (within the margin) is motion, not a fault: the run ends normally."""
    log = tmp_path / "small.csv"
    r, srv = run_udp(bindir, scenario, log, ("--fault-jump-at", "300:3"))
    check_safe_stop(log, "run_time", r.returncode, 0, r.stderr, "run time")
    assert srv.last_volts() == (0.0, 0.0)


@PROPERTY
@given(k=st.integers(min_value=0, max_value=900))
def test_nan_reading_at_any_period(bindir: Path, scenario: Path, tmp_path_factory: pytest.TempPathFactory,
                                   k: int) -> None:
    """A NaN pitch reading at a random period (sim backend): nothing computed from it is written."""
    log = tmp_path_factory.mktemp("nan") / "n.csv"
    r = subprocess.run(rig_cmd(bindir, scenario, log, "--inject-nan", str(k)), capture_output=True, text=True,
                       timeout=60)
    d = check_safe_stop(log, "nonfinite", r.returncode, 1, r.stderr, "non-finite state z[0]")
    c = d[d["row_kind"] == 0]
    assert len(c) == 0 or c["t"][-1] < k * T + 1e-9
    assert math.isnan(d["theta"][-1])


def test_nan_hook_fires_when_an_overrun_skips_its_period(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """Every period from 100 on sleeps 5 ms (1 ms periods), so the loop never runs period 101: the NaN of
    ``--inject-nan 101`` comes at the first period after it, once (it was never injected when the hook
    fired on ``k == K`` only: the run then ended on the overrun streak, or at its run time)."""
    log = tmp_path / "skip.csv"
    r = tr.run(rig_cmd(bindir, scenario, log, "--inject-nan", "101"), env={"HELI_RIG_INJECT_STALL": "100:5"})
    d = check_safe_stop(log, "nonfinite", r.returncode, 1, r.stderr, "non-finite state z[0]")
    hits = re.findall(r"TEST HOOK --inject-nan 101: theta of period (\d+) is NaN", r.stderr)
    assert len(hits) == 1 and int(hits[0]) > 101, r.stderr[-2000:]  # period 101 itself was skipped
    c = d[d["row_kind"] == 0]
    assert c["t"][-1] < 101 * T - T / 2  # every period controlled came before K
    assert math.isnan(d["theta"][-1])


# ------------------------------------------------------------------ I/O faults

def test_io_timeout_when_the_server_stops_answering(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """The server receives but does not answer from period 400 on: rig.udp_max_lost timeouts, then 0 V."""
    log = tmp_path / "mute.csv"
    r, srv = run_udp(bindir, scenario, log, ("--stop-answering-at", "400"))
    d = check_safe_stop(log, "io", r.returncode, 1, r.stderr, "replies lost in a row")
    assert 0.39 < d["t"][-1] < 0.5
    assert tr.read_stats(log)["io_lost"] >= 5
    assert srv.last_volts() == (0.0, 0.0)  # the 0 V write reached the (silent) plant


@PROPERTY
@given(k=st.integers(min_value=1, max_value=900))
def test_plant_process_killed_at_any_period(bindir: Path, scenario: Path,
                                            tmp_path_factory: pytest.TempPathFactory, k: int) -> None:
    """The plant server dies (SIGKILL) at a random period: lost replies, safe stop, log complete."""
    log = tmp_path_factory.mktemp("die") / "d.csv"
    r, srv = run_udp(bindir, scenario, log, ("--die-at", str(k)))
    assert srv.proc.returncode == -signal.SIGKILL
    d = check_safe_stop(log, "io", r.returncode, 1, r.stderr, "lost in a row")
    c = d[d["row_kind"] == 0]
    assert c["t"][-1] >= (k - 1) * T - 1e-9  # ran up to the death, held counts for the lost replies after it


# ----------------------------------------------------------------- signals

def wait_for_rows(log: Path, proc: subprocess.Popen[str], rows: int = 100, limit_s: float = 30.0) -> None:
    """Wait until the loop has logged some periods (the signal then hits the loop, not the start-up)."""
    t_end = time.monotonic() + limit_s
    while time.monotonic() < t_end and proc.poll() is None:
        if log.exists() and log.read_text().count("\n") > rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"heli_rig logged fewer than {rows} rows in {limit_s} s")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_signals_with_the_udp_backend(bindir: Path, tmp_path: Path, sig: int) -> None:
    """SIGINT/SIGTERM/SIGHUP mid-run: exit 128 + N, and the plant received 0 V last."""
    sc = tr.write_scenario(tmp_path / "long.json", run_time_s=60.0, lock_memory=False, realtime=False,
                           max_overrun_streak=200)
    # a 60 s run at ts = 0.5 s is refused by heli_rig's start-up gain check: freeze earlier
    text = json.loads(sc.read_text())
    text["timing"]["ts"] = 0.2
    sc.write_text(json.dumps(text))
    log = tmp_path / "sig.csv"
    srv = Server(bindir, sc)
    try:
        rig = subprocess.Popen(rig_cmd(bindir, sc, log, port=srv.port), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        try:
            wait_for_rows(log, rig)
            rig.send_signal(sig)
            _, err = rig.communicate(timeout=20)
        finally:
            if rig.poll() is None:
                rig.kill()
                rig.wait()
    finally:
        srv.finish()
    check_safe_stop(log, "signal", rig.returncode, 128 + sig, err, f"stopped by signal {int(sig)}")
    assert srv.last_volts() == (0.0, 0.0)


# ------------------------------------------------------------------ logging

def test_log_on_dev_full_refuses_to_start(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """A log that cannot be written at all: exit 2 before the backend is opened (no motor driven)."""
    log = tmp_path / "full.csv"
    log.symlink_to("/dev/full")
    r, srv = run_udp(bindir, scenario, log)
    assert r.returncode == 2
    assert "cannot write log" in r.stderr and "No space left on device" in r.stderr
    assert "run ended" not in srv.err and "(0 volts packets)" in srv.err  # the plant never heard from us


def test_log_in_a_read_only_location_refuses_to_start(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """/proc does not take new files (even for root): exit 2, the Quanser double never opened."""
    calls = tmp_path / "hil_calls.log"
    r = tr.run([str(bindir / "heli_rig_qdouble"), str(scenario), "--backend", "quanser", "--no-realtime",
                "--log", "/proc/heli_rig_hardening_test.csv"], env={"HIL_DOUBLE_LOG": str(calls)})
    assert r.returncode == 2
    assert "cannot open log /proc/heli_rig_hardening_test.csv" in r.stderr
    assert not calls.exists() or "hil_open" not in calls.read_text()


def _limit_file_size() -> None:
    """preexec: a 64 KiB file size limit (the disk 'fills up' mid-run); EFBIG instead of SIGXFSZ."""
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def test_log_write_failing_mid_run_makes_a_safe_stop(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """The log stops taking data after 64 KiB (about 150 rows): the loop stops safely and says so."""
    log = tmp_path / "fsize.csv"
    r, srv = run_udp(bindir, scenario, log, preexec_fn=_limit_file_size, restore_signals=False)
    assert r.returncode == 1, r.stderr[-2000:]
    assert "write failed" in r.stderr and "File too large" in r.stderr
    assert "safe stop (0 V written): log" in r.stderr
    stats = tr.read_stats(log)
    assert stats["cause"] == "log" and stats["last_dac"] == [0.0, 0.0] and stats["safe_stop_rc"] == 0
    assert srv.last_volts() == (0.0, 0.0)  # the backend side: 0 V was the last write
    # what reached the disk is readable: whole rows up to the limit
    lines = log.read_text().splitlines()
    rows = [ln for ln in lines[1:] if ln.count(",") == lines[0].count(",")]
    assert len(rows) >= 50
    np.array([[float(x) for x in ln.split(",")] for ln in rows[:-1]])


# ----------------------------------------------------------- timing and end

def test_deadline_overrun_streak_makes_a_safe_stop(bindir: Path, tmp_path: Path) -> None:
    """TEST HOOK HELI_RIG_INJECT_STALL: every period from 200 on takes 3 ms: more than 10 misses in a row."""
    sc = tr.write_scenario(tmp_path / "stall.json", run_time_s=2.0, lock_memory=False, realtime=False,
                           max_overrun_streak=10)
    log = tmp_path / "stall.csv"
    r = tr.run(rig_cmd(bindir, sc, log), env={"HELI_RIG_INJECT_STALL": "200:3"})
    assert "TEST HOOK HELI_RIG_INJECT_STALL" in r.stderr
    check_safe_stop(log, "overrun", r.returncode, 1, r.stderr, "missed deadlines in a row")
    st_ = tr.read_stats(log)
    assert st_["overrun_streak_max"] > 10  # every missed deadline counts; the stop comes at the first > 10


def test_one_long_stall_is_an_overrun_fault(bindir: Path, tmp_path: Path) -> None:
    """The process stopped for 0.3 s (SIGSTOP/SIGCONT): 300 deadlines missed at once count as 300 in a row."""
    sc = tr.write_scenario(tmp_path / "stop.json", run_time_s=20.0, lock_memory=False, realtime=False,
                           max_overrun_streak=50)
    log = tmp_path / "stop.csv"
    p = subprocess.Popen(rig_cmd(bindir, sc, log), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_rows(log, p)
        p.send_signal(signal.SIGSTOP)
        time.sleep(0.3)
        p.send_signal(signal.SIGCONT)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    check_safe_stop(log, "overrun", p.returncode, 1, err, "missed deadlines in a row")
    assert tr.read_stats(log)["overrun_streak_max"] >= 250


def test_bad_stall_hook_is_a_usage_error(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    r = tr.run(rig_cmd(bindir, scenario, tmp_path / "x.csv"), env={"HELI_RIG_INJECT_STALL": "abc"})
    assert r.returncode == 2 and "HELI_RIG_INJECT_STALL" in r.stderr


def test_run_time_reached_ends_with_0V(bindir: Path, scenario: Path, tmp_path: Path) -> None:
    """The normal end is the same exit path: 0 V last, exit 0 (documented), the plant saw 0 V."""
    log = tmp_path / "end.csv"
    r, srv = run_udp(bindir, scenario, log, extra=("--run-time", "0.5"))
    d = check_safe_stop(log, "run_time", r.returncode, 0, r.stderr, "run time 0.5 s reached")
    assert 0.49 < d["t"][-1] < 0.51
    assert srv.last_volts() == (0.0, 0.0)
