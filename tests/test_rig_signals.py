"""heli_rig's signals, output faults, start-up order and JSON; the plant server's watchdog,
peer binding and bounds (issue 11; harness/README-rig.md).

Every child runs with the signal dispositions a user's shell gives (:func:`shell_defaults`:
all default, none blocked; Python itself ignores SIGPIPE and SIGXFSZ) and without core
files. Signals go to a run of the udp backend against ``heli_plant_server``, whose
``--report`` JSON says what the plant received and applied last. Every JSON file is
read with a strict parser (no NaN/Infinity). Timing is printed (``pytest -s``); the
only time bounds asserted are generous ones (seconds where the design is milliseconds).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import resource
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import rig_proto as rp
import test_rig as tr
from heli_ptc.tools import harness

pytestmark = pytest.mark.realtime  # runs heli_rig against the wall clock (tests/xdist_gate.py)

ROOT = Path(__file__).resolve().parent.parent

#: Caught: each one is a request for the safe stop (exit 128 + N).
STOP_SIGNALS = [signal.SIGHUP, signal.SIGINT, signal.SIGQUIT, signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2,
                signal.SIGALRM, signal.SIGVTALRM, signal.SIGPROF, signal.SIGXCPU, signal.SIGIO, signal.SIGPWR,
                signal.SIGSTKFLT, signal.SIGRTMIN, signal.SIGRTMIN + 1, signal.SIGRTMAX]
#: Ignored: the failing write returns EPIPE / EFBIG instead.
IGNORED_SIGNALS = [signal.SIGPIPE, signal.SIGXFSZ]
#: Left at their default (crashes, debugger, uncatchable): the plant server's watchdog brings 0 V.
DEADLY_SIGNALS = [signal.SIGKILL, signal.SIGSEGV, signal.SIGABRT, signal.SIGTRAP]


def sig_id(sig: int) -> str:
    """heli_rig's name of a signal: SIGINT, ..., SIGRTMIN+n."""
    if sig >= signal.SIGRTMIN:
        return f"SIGRTMIN+{sig - signal.SIGRTMIN}"
    return signal.Signals(sig).name


def shell_defaults() -> None:
    """preexec: every signal at its default disposition and unblocked, as a shell starts a program; no cores."""
    for s in signal.valid_signals():
        if s in (signal.SIGKILL, signal.SIGSTOP):
            continue
        with contextlib.suppress(OSError, ValueError, RuntimeError):
            signal.signal(s, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_SETMASK, [])
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def strict_json(text: str) -> dict:
    """json.loads that refuses NaN / Infinity (Python accepts them by default); bare inf/nan fail anyway."""
    def refuse(const: str) -> None:
        raise ValueError(f"not JSON: {const}")

    return json.loads(text, parse_constant=refuse)


def stats(log: Path) -> dict:
    return strict_json(Path(str(log) + ".stats.json").read_text())


def header_value(name: str) -> int:
    """An integer #define of harness/include/heli_io.h."""
    m = re.search(rf"#define {name} (\d+)", (ROOT / "harness" / "include" / "heli_io.h").read_text())
    assert m, name
    return int(m.group(1))


@pytest.fixture(scope="module")
def bindir() -> Path:
    return harness.build("rig", targets=tr.TARGETS)


@pytest.fixture(scope="module")
def long_sc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """60 s at 1 kHz (the signal arrives long before the end), ts = 0.2 s (the gain check carries it)."""
    return tr.write_scenario(tmp_path_factory.mktemp("sig") / "long.json", ts=0.2, run_time_s=60.0,
                             lock_memory=False, realtime=False)


@pytest.fixture(scope="module")
def short_sc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tr.write_scenario(tmp_path_factory.mktemp("short") / "short.json", run_time_s=1.0, lock_memory=False,
                             realtime=False)


@pytest.fixture(scope="module")
def slow_check_sc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A valid scenario whose gain check takes hours: timing.tp = 1e6 s, ts = 9e5 s (psi = 10); the check
    simulates to ts + 5 s at 1 kHz (see the report on limit.c)."""
    p = tr.write_scenario(tmp_path_factory.mktemp("slow") / "slow.json", run_time_s=1.0, lock_memory=False,
                          realtime=False)
    sc = json.loads(p.read_text())
    sc["timing"].update(tp=1e6, ts=9e5)
    p.write_text(json.dumps(sc))
    return p


class Plant:
    """heli_plant_server with a --report file; :meth:`finish` stops it and returns the report."""

    def __init__(self, bindir: Path, scenario: Path, tmp: Path, *extra: str, default_watchdog: bool = False) -> None:
        self.report = tmp / "plant.report.json"
        if default_watchdog:  # exactly the given options (tr.start_server adds a generous watchdog)
            self.proc = subprocess.Popen([str(bindir / "heli_plant_server"), str(scenario), "--port", "0",
                                          "--report", str(self.report), *extra], stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True, preexec_fn=shell_defaults)
            self.port = int(self.proc.stdout.readline().rsplit(":", 1)[1])
        else:
            self.proc, self.port = tr.start_server(bindir, scenario, "--report", str(self.report), *extra,
                                                   preexec_fn=shell_defaults)
        self.err = ""

    def read(self) -> dict | None:
        return strict_json(self.report.read_text()) if self.report.exists() else None

    def wait_for(self, pred: Callable[[dict], bool], limit_s: float = 30.0) -> dict:
        """Poll the report until pred(report) holds."""
        t_end = time.monotonic() + limit_s
        while time.monotonic() < t_end:
            rep = self.read()
            if rep is not None and pred(rep):
                return rep
            time.sleep(0.01)
        raise AssertionError(f"plant report never matched; last: {self.read()}")

    def finish(self) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, self.err = self.proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, self.err = self.proc.communicate()
        assert self.proc.returncode == 0, self.err[-2000:]
        rep = self.read()
        assert rep is not None, self.err[-2000:]
        return rep


def rig_cmd(bindir: Path, scenario: Path, log: Path | str, *extra: str, port: int | None = None) -> list[str]:
    cmd = [str(bindir / "heli_rig"), str(scenario), "--log", str(log), "--no-realtime", *extra]
    if port is not None:
        cmd += ["--backend", "udp", "--udp-port", str(port)]
    return cmd


def start_rig(cmd: list[str], **popen: object) -> subprocess.Popen[str]:
    kw: dict = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True, "preexec_fn": shell_defaults}
    return subprocess.Popen(cmd, **{**kw, **popen})


def reap(proc: subprocess.Popen[str], timeout: float = 60.0) -> str:
    """Wait for the process (killing it on a timeout); return its stderr."""
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        raise
    return err or ""


class StderrWatch(threading.Thread):
    """Collect a process's stderr lines; :meth:`wait_for` a line containing some text."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        super().__init__(daemon=True)
        self.proc, self.lines, self.cond = proc, [], threading.Condition()
        self.start()

    def run(self) -> None:
        for line in self.proc.stderr:
            with self.cond:
                self.lines.append(line)
                self.cond.notify_all()

    def wait_for(self, text: str, limit_s: float = 60.0) -> None:
        with self.cond:
            ok = self.cond.wait_for(lambda: any(text in ln for ln in self.lines) or not self.is_alive(), limit_s)
            assert ok and any(text in ln for ln in self.lines), f"no '{text}' in {self.lines}"

    def text(self) -> str:
        self.join(timeout=60)
        return "".join(self.lines)


def assert_plant_saw_0V(rep: dict) -> None:
    run = rep["last_run"]
    assert run["last_dac"] == [0.0, 0.0] and run["applied_dac"] == [0.0, 0.0], run


# ---------------------------------------------------------------------- signals

@pytest.mark.parametrize("sig", STOP_SIGNALS, ids=sig_id)
def test_every_stop_signal_makes_the_safe_stop(bindir: Path, long_sc: Path, tmp_path: Path, sig: int) -> None:
    """Mid-run, with the default dispositions: exit 128 + N, cause named, log flushed, the plant got 0 V last."""
    plant = Plant(bindir, long_sc, tmp_path)
    log = tmp_path / "sig.csv"
    try:
        rig = start_rig(rig_cmd(bindir, long_sc, log, port=plant.port))
        tr.wait_for_rows(log, rig)
        rig.send_signal(sig)
        err = reap(rig)
    finally:
        rep = plant.finish()
    assert rig.returncode == 128 + sig, err[-2000:]
    assert f"stopped by signal {int(sig)} ({sig_id(sig)})" in err and "safe stop (0 V written): signal" in err
    st = stats(log)
    assert (st["cause"], st["signal"], st["signal_name"], st["phase"]) == ("signal", sig, sig_id(sig), "loop")
    assert st["exit_code"] == 128 + sig
    d = np.atleast_1d(tr.read_log(log))
    assert st["log_rows"] == len(d) and st["log_dropped"] == 0
    tr.assert_safe_end(d, st)
    assert_plant_saw_0V(rep)
    assert rep["last_run"]["ended_by"] == "bye" and rep["last_run"]["samples"] > 100


@pytest.mark.parametrize("sig", IGNORED_SIGNALS, ids=sig_id)
def test_sigpipe_and_sigxfsz_are_ignored(bindir: Path, long_sc: Path, tmp_path: Path, sig: int) -> None:
    """Sent from outside they change nothing: the run goes on until a SIGTERM stops it."""
    plant = Plant(bindir, long_sc, tmp_path)
    log = tmp_path / "ign.csv"
    try:
        rig = start_rig(rig_cmd(bindir, long_sc, log, port=plant.port))
        tr.wait_for_rows(log, rig)
        rig.send_signal(sig)
        tr.wait_for_rows(log, rig, rows=600)  # still running well after it
        rig.send_signal(signal.SIGTERM)
        err = reap(rig)
    finally:
        rep = plant.finish()
    assert rig.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert stats(log)["signal"] == signal.SIGTERM
    assert_plant_saw_0V(rep)


@pytest.mark.parametrize("sig", DEADLY_SIGNALS, ids=sig_id)
def test_a_killed_rig_is_zeroed_by_the_plant_watchdog(bindir: Path, long_sc: Path, tmp_path: Path,
                                                      sig: int) -> None:
    """SIGKILL (and the crash signals, deliberately not caught) end heli_rig with the last volts applied:
    the plant server's watchdog sets them to 0 V after its timeout. Measured: kill -> 0 V at the plant."""
    periods = 500  # 0.5 s at 1 kHz: a loaded CI machine must not fire it before the kill (the default: below)
    plant = Plant(bindir, long_sc, tmp_path, "--watchdog-periods", str(periods))
    log = tmp_path / "kill.csv"
    try:
        rig = start_rig(rig_cmd(bindir, long_sc, log, port=plant.port))
        tr.wait_for_rows(log, rig)
        t_kill = time.monotonic()  # CLOCK_MONOTONIC, the server's clock too
        rig.send_signal(sig)
        reap(rig)
        rep = plant.wait_for(lambda r: r["last_run"]["ended_by"] == "watchdog")
    finally:
        final = plant.finish()
    assert rig.returncode == -sig
    run = rep["last_run"]
    assert run["applied_dac"] == [0.0, 0.0] and run["watchdog_fired"] is True
    assert run["last_dac"] != [0.0, 0.0]  # the rig never sent 0 V: the watchdog did it
    timeout = run["watchdog_timeout_s"]
    assert timeout == pytest.approx(periods * 1e-3)
    assert run["watchdog_silence_s"] >= timeout  # never early
    to_zero = run["watchdog_fired_at_s"] - t_kill
    print(f"\n[{sig_id(sig)}] kill -> 0 V at the plant: {to_zero * 1e3:.1f} ms (timeout {timeout * 1e3:.0f} ms, "
          f"silence since the last VOLTS {run['watchdog_silence_s'] * 1e3:.1f} ms)")
    assert to_zero < timeout + 5.0  # generous: the design is the timeout plus about 1 ms
    assert "WATCHDOG: no valid VOLTS" in plant.err and final["watchdog_fired"] == 1


def test_watchdog_default_is_10_periods_at_least_10_ms(bindir: Path, short_sc: Path, tmp_path: Path) -> None:
    """The default: 10 periods, at least 10 ms, from the HELLO or the last valid VOLTS; after it fired the
    run is over (no reply to the old peer, its VOLTS recorded but not applied); a new HELLO starts anew."""
    plant = Plant(bindir, short_sc, tmp_path, "--watchdog-periods", "10")  # = the default, given explicitly
    c = rp.Client(plant.port)
    try:
        for seq, (period, want) in enumerate(((1e-3, 0.010), (1e-4, 0.010), (1e-2, 0.100))):
            c.send(rp.hello(10 * seq, period, 10))
            assert rp.parse_counts(c.recv(10.0))[3] == 0
            c.send(rp.volts(10 * seq + 1, 1.5, -2.0))
            rep = plant.wait_for(lambda r, p=period: r["last_run"]["period_s"] == p
                                 and r["last_run"]["ended_by"] == "watchdog")
            run = rep["last_run"]
            assert run["watchdog_timeout_s"] == pytest.approx(want)
            assert run["watchdog_silence_s"] >= want and run["applied_dac"] == [0.0, 0.0]
            print(f"\n[watchdog, period {period:g} s] fired after {run['watchdog_silence_s'] * 1e3:.2f} ms "
                  f"(timeout {want * 1e3:g} ms)")
            c.send(rp.sample(10 * seq + 2, 1))
            assert c.recv(0.3) is None  # the run ended: no reply
            c.send(rp.volts(10 * seq + 3, 3.0, 3.0))
        time.sleep(0.2)
    finally:
        c.close()
        final = plant.finish()
    assert final["watchdog_periods"] == 10 and final["watchdog_fired"] == 3
    # the VOLTS sent after the last firing: recorded, not applied
    assert final["stale_packets"] >= 3 and final["last_run"]["last_dac"] == [3.0, 3.0]
    assert final["last_run"]["applied_dac"] == [0.0, 0.0]


def test_plant_server_default_watchdog_option(bindir: Path, short_sc: Path, tmp_path: Path) -> None:
    """Without --watchdog-periods the server runs the documented default; 0 is refused."""
    plant = Plant(bindir, short_sc, tmp_path, default_watchdog=True)
    c = rp.Client(plant.port)
    try:
        c.send(rp.hello(0, 1e-3, 10))
        assert rp.parse_counts(c.recv(10.0))[3] == 0
        rep = plant.wait_for(lambda r: r["last_run"]["ended_by"] == "watchdog")
    finally:
        c.close()
        plant.finish()
    assert rep["watchdog_periods"] == 10 and rep["watchdog_min_s"] == 0.01
    assert rep["last_run"]["watchdog_timeout_s"] == pytest.approx(0.010)
    assert rep["last_run"]["watchdog_silence_s"] >= 0.010  # armed by the HELLO itself
    r = tr.run([str(bindir / "heli_plant_server"), str(short_sc), "--watchdog-periods", "0"])
    assert r.returncode == 2 and "--watchdog-periods" in r.stderr


# ------------------------------------------------------- the plant server's peer

def test_plant_server_binds_the_run_to_the_hello_peer(bindir: Path, short_sc: Path, tmp_path: Path) -> None:
    """During a run, packets from any other sender are ignored (no reply, not applied) and counted."""
    plant = Plant(bindir, short_sc, tmp_path, "--watchdog-periods", "1000000")
    a, b = rp.Client(plant.port), rp.Client(plant.port)
    try:
        a.send(rp.hello(0, 1e-3, 10))
        assert rp.parse_counts(a.recv(10.0))[3] == 0
        b.send(rp.hello(0, 1e-3, 10))
        assert b.recv(0.3) is None  # cannot take the run over
        b.send(rp.sample(1, 5))
        assert b.recv(0.3) is None
        b.send(rp.volts(2, 9.0, 9.0))
        b.send(rp.bye(3))  # cannot end it either
        a.send(rp.sample(1, 3))
        assert rp.parse_counts(a.recv(10.0))[3] == 3  # the run goes on
        a.send(rp.volts(2, 0.5, 0.25))
        a.send(rp.bye(3))
        rep = plant.wait_for(lambda r: r["last_run"]["ended_by"] == "bye")
        assert rep["last_run"]["from_other_senders"] == 4 and rep["last_run"]["last_dac"] == [0.5, 0.25]
        assert rep["last_run"]["peer"] == f"127.0.0.1:{a.sock.getsockname()[1]}"
        b.send(rp.hello(4, 1e-3, 10))  # released: anyone may start the next run
        assert rp.parse_counts(b.recv(10.0))[3] == 0
    finally:
        a.close()
        b.close()
        final = plant.finish()
    assert final["from_other_senders"] == 4
    assert "4 from other senders ignored" in plant.err


def test_plant_server_bounds_hello_and_the_cost_of_a_request(bindir: Path, short_sc: Path, tmp_path: Path) -> None:
    """HELLO: period in [1e-6, 1] s, at most 1000 substeps; one SAMPLE advances at most HELI_SRV_MAX_STEPS
    sub-steps (its reply then carries the sample reached). Measured: the cost of the largest request."""
    max_steps, max_sub = header_value("HELI_SRV_MAX_STEPS"), header_value("HELI_SRV_MAX_SUBSTEPS")
    plant = Plant(bindir, short_sc, tmp_path, "--watchdog-periods", "1000000")
    c = rp.Client(plant.port)
    try:
        c.send(rp.hello(0, 1e-3, max_sub + 1))
        assert c.recv(0.3) is None
        c.send(rp.hello(1, 1e-7, 10))
        assert c.recv(0.3) is None
        c.send(rp.hello(2, 1e-3, max_sub))
        assert rp.parse_counts(c.recv(10.0))[3] == 0
        t0 = time.perf_counter()
        c.send(rp.sample(3, 10**12))
        reply = c.recv(60.0)
        dt = time.perf_counter() - t0
        assert reply is not None and rp.parse_counts(reply)[3] == max_steps // max_sub
        print(f"\n[plant server] the largest request ({max_steps} sub-steps) took {dt * 1e3:.1f} ms")
        c.send(rp.sample(4, max_steps // max_sub + 1))  # still serving
        assert rp.parse_counts(c.recv(10.0))[3] == max_steps // max_sub + 1
    finally:
        c.close()
        rep = plant.finish()
    assert rep["refused_hellos"] == 2 and "HELLO refused" in plant.err


# ------------------------------------------------ the rig checks every COUNTS field

def _fake_case(kind: str) -> tuple[object, str, str]:
    """reply_k for the fake server, the expected cause and words of the message."""
    wrong_at = 50
    cases = {
        "hello_k5": (lambda w, k: 5 if w == "hello" else k, "open", "reply to sample 0 carries sample index 5"),
        "sample_k0": (lambda w, k: 0 if w == "sample" and k >= wrong_at else k, "io", "carries sample index 0"),
        "sample_next": (lambda w, k: k + 1 if w == "sample" and k >= wrong_at else k, "io", "protocol error"),
        "sample_absurd": (lambda w, k: 2**62 if w == "sample" and k >= wrong_at else k, "io",
                          f"carries sample index {2**62}"),
        "sample_negative": (lambda w, k: -1 if w == "sample" and k >= wrong_at else k, "io", "lost in a row"),
    }
    return cases[kind]


@pytest.mark.parametrize("kind", ["hello_k5", "sample_k0", "sample_next", "sample_absurd", "sample_negative"])
def test_rig_rejects_a_counts_reply_for_another_sample(bindir: Path, tmp_path: Path, kind: str) -> None:
    """A fake plant server replies with the right sequence number but another sample index (k): the rig stops
    safely (a negative k does not even decode: counted bad, so the reply is lost)."""
    sc = tr.write_scenario(tmp_path / "fake.json", run_time_s=2.0, lock_memory=False, realtime=False,
                           udp_timeout_ms=50.0, udp_max_lost=5)
    reply_k, cause, words = _fake_case(kind)
    fake = rp.FakeServer(-233, 273, reply_k)  # the counts of the scenario's z(0): the rig sits still
    fake.start()
    log = tmp_path / "fake.csv"
    try:
        r = subprocess.run(rig_cmd(bindir, sc, log, port=fake.port), capture_output=True, text=True, timeout=120,
                           preexec_fn=shell_defaults)
    finally:
        fake.stop()
    assert r.returncode == 1, r.stderr[-2000:]
    st = stats(log)
    assert st["cause"] == cause and words in st["message"], st["message"]
    d = np.atleast_1d(tr.read_log(log))
    tr.assert_safe_end(d, st)
    if cause == "open":
        assert fake.volts_packets == 0 and "gain check" not in r.stderr  # failed fast, nothing driven
        return
    assert fake.last_volts == (0.0, 0.0)
    if kind == "sample_negative":  # undecodable: counted bad, the held counts carry 4 periods, the 5th stops
        assert st["io_bad"] >= 5 and st["io_lost"] >= 5
    else:  # the wrong reply itself stops the loop: nothing after period 49 was controlled
        c = d[d["row_kind"] == 0]
        assert c["t"][-1] < 0.05 + 1e-9 and st["io_bad"] == 1


def test_rig_against_an_honest_fake_server_runs_to_the_end(bindir: Path, tmp_path: Path) -> None:
    """The control case of the test above: the same fake, honest, is a working plant for the rig."""
    sc = tr.write_scenario(tmp_path / "fake.json", run_time_s=0.3, lock_memory=False, realtime=False,
                           udp_timeout_ms=50.0, udp_max_lost=5)
    fake = rp.FakeServer(-233, 273)
    fake.start()
    log = tmp_path / "honest.csv"
    try:
        r = subprocess.run(rig_cmd(bindir, sc, log, port=fake.port), capture_output=True, text=True, timeout=120,
                           preexec_fn=shell_defaults)
    finally:
        fake.stop()
    assert r.returncode == 0, r.stderr[-2000:]
    assert fake.hellos == 2 and fake.last_volts == (0.0, 0.0)  # the start-up probe, then the run
    tr.assert_safe_end(np.atleast_1d(tr.read_log(log)), stats(log))


# --------------------------------------------------------------- output faults

def test_log_fifo_whose_reader_leaves_makes_a_safe_stop(bindir: Path, long_sc: Path, tmp_path: Path) -> None:
    """EPIPE (SIGPIPE at its default would kill heli_rig with the volts applied): a log fault, 0 V last."""
    fifo = tmp_path / "log.fifo"
    os.mkfifo(fifo)
    rfd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    plant = Plant(bindir, long_sc, tmp_path)
    got = b""
    try:
        rig = start_rig(rig_cmd(bindir, long_sc, fifo, port=plant.port))
        t_end = time.monotonic() + 60
        while got.count(b"\n") < 200 and time.monotonic() < t_end and rig.poll() is None:
            try:
                got += os.read(rfd, 1 << 16)
            except BlockingIOError:
                time.sleep(0.02)
        os.close(rfd)  # the reader leaves
        err = reap(rig)
    finally:
        rep = plant.finish()
    assert got.count(b"\n") >= 200
    assert rig.returncode == 1, err[-2000:]
    assert "safe stop (0 V written): log" in err and "Broken pipe" in err
    st = stats(fifo)
    assert st["cause"] == "log" and st["log_error"] == "Broken pipe" and st["last_dac"] == [0.0, 0.0]
    assert_plant_saw_0V(rep)


def test_log_fifo_whose_reader_stalls_makes_a_safe_stop_and_the_exit_is_bounded(bindir: Path, long_sc: Path,
                                                                                tmp_path: Path) -> None:
    """A reader that keeps the FIFO open but stops reading: the ring fills (8192 rows), then
    RIG_LOG_MAX_DROP_STREAK dropped rows make a log fault and the safe stop; the exit waits at most
    RIG_LOG_JOIN_MS for the blocked writer instead of hanging (review finding)."""
    fifo = tmp_path / "stall.fifo"
    os.mkfifo(fifo)
    rfd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # opened, never read
    try:
        rig = start_rig(rig_cmd(bindir, long_sc, fifo))
        err = reap(rig, timeout=120)
    finally:
        os.close(rfd)
    assert rig.returncode == 1, err[-2000:]
    assert "safe stop (0 V written): log" in err, err[-2000:]
    st = stats(fifo)
    assert st["cause"] == "log" and st["last_dac"] == [0.0, 0.0], st
    assert st["log_dropped"] >= 1000


def test_log_fifo_without_a_reader_fails_fast(bindir: Path, slow_check_sc: Path, tmp_path: Path) -> None:
    """open() does not block on it: exit 2 at once, before the (here: hours long) gain check."""
    fifo = tmp_path / "lonely.fifo"
    os.mkfifo(fifo)
    r = subprocess.run(rig_cmd(bindir, slow_check_sc, fifo), capture_output=True, text=True, timeout=60,
                       preexec_fn=shell_defaults)
    assert r.returncode == 2 and "a FIFO without a reader" in r.stderr
    assert "gain check" not in r.stderr and not Path(str(fifo) + ".stats.json").exists()


def _fsize_64k() -> None:
    shell_defaults()  # SIGXFSZ at its default: it would kill heli_rig
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))


def test_file_size_limit_makes_a_safe_stop_with_whole_rows(bindir: Path, short_sc: Path, tmp_path: Path) -> None:
    """RLIMIT_FSIZE reached with the default SIGXFSZ disposition: EFBIG, a log fault, 0 V last; the file holds
    whole rows only (the row cut at the limit is truncated away) and says how many."""
    log = tmp_path / "fsize.csv"
    plant = Plant(bindir, short_sc, tmp_path)
    try:
        rig = start_rig(rig_cmd(bindir, short_sc, log, port=plant.port), preexec_fn=_fsize_64k)
        err = reap(rig)
    finally:
        rep = plant.finish()
    assert rig.returncode == 1, err[-2000:]
    assert "File too large" in err and "safe stop (0 V written): log" in err
    st = stats(log)
    assert st["cause"] == "log" and st["log_error"] == "File too large"
    text = log.read_bytes()
    assert 0 < len(text) <= 64 * 1024 and text.endswith(b"\n")
    lines = text.decode().splitlines()
    assert all(ln.count(",") == lines[0].count(",") for ln in lines), "a row was cut"
    assert st["log_rows"] == len(lines) - 1 >= 30
    np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    assert_plant_saw_0V(rep)


def test_closed_stderr_and_stdout_do_not_change_the_outcome(bindir: Path, short_sc: Path, tmp_path: Path) -> None:
    """stderr/stdout into a pipe nobody reads (EPIPE on every message): still exit 0, the record written."""
    log = tmp_path / "quiet.csv"
    r_fd, w_fd = os.pipe()
    os.close(r_fd)
    try:
        p = subprocess.Popen(rig_cmd(bindir, short_sc, log, "--run-time", "0.5"), stdout=w_fd, stderr=w_fd,
                             preexec_fn=shell_defaults)
    finally:
        os.close(w_fd)
    assert p.wait(timeout=60) == 0  # not -13 (SIGPIPE)
    st = stats(log)
    assert st["cause"] == "run_time" and st["exit_code"] == 0
    tr.assert_safe_end(np.atleast_1d(tr.read_log(log)), st)


def _close_fd2() -> None:
    shell_defaults()
    os.close(2)


def test_started_with_fd_2_closed_the_log_stays_clean(bindir: Path, short_sc: Path, tmp_path: Path) -> None:
    """A closed fd 2 is taken by /dev/null first, so the log file never becomes "stderr"."""
    log = tmp_path / "fd2.csv"
    r = subprocess.run(rig_cmd(bindir, short_sc, log, "--run-time", "0.3"), stdout=subprocess.DEVNULL,
                       timeout=60, preexec_fn=_close_fd2)
    assert r.returncode == 0
    assert b"heli_rig" not in log.read_bytes()
    tr.assert_safe_end(np.atleast_1d(tr.read_log(log)), stats(log))


# ---------------------------------------------------------------- start-up order

def test_unwritable_log_fails_before_the_gain_check(bindir: Path, slow_check_sc: Path, tmp_path: Path) -> None:
    log = tmp_path / "full.csv"
    log.symlink_to("/dev/full")
    r = subprocess.run(rig_cmd(bindir, slow_check_sc, log), capture_output=True, text=True, timeout=60,
                       preexec_fn=shell_defaults)
    assert r.returncode == 2 and "cannot write log" in r.stderr and "gain check" not in r.stderr


def test_unreachable_backend_fails_before_the_gain_check(bindir: Path, slow_check_sc: Path, tmp_path: Path) -> None:
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there
    log = tmp_path / "nosrv.csv"
    r = subprocess.run(rig_cmd(bindir, slow_check_sc, log, port=port), capture_output=True, text=True, timeout=60,
                       preexec_fn=shell_defaults)
    assert r.returncode == 1 and "no plant server answered" in r.stderr and "gain check" not in r.stderr
    st = stats(log)
    assert (st["cause"], st["phase"], st["gain_check"]) == ("open", "backend_open", None)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=sig_id)
def test_signal_during_the_gain_check_stops_at_once(bindir: Path, slow_check_sc: Path, tmp_path: Path,
                                                    sig: int) -> None:
    """The check would take hours; the signal stops heli_rig at once (the check is abandoned), cause named."""
    log = tmp_path / "check.csv"
    rig = start_rig(rig_cmd(bindir, slow_check_sc, log))
    watch = StderrWatch(rig)
    try:
        watch.wait_for("gain check running")
        t0 = time.monotonic()
        rig.send_signal(sig)
        rc = rig.wait(timeout=60)
        dt = time.monotonic() - t0
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.wait()
    err = watch.text()
    print(f"\n[{sig_id(sig)} during the gain check] exit after {dt * 1e3:.1f} ms")
    assert rc == 128 + sig, err[-2000:]
    assert "during start-up: gain_check" in err
    st = stats(log)
    assert (st["cause"], st["phase"], st["gain_check"], st["periods"]) == ("signal", "gain_check", None, 0)
    d = np.atleast_1d(tr.read_log(log))
    assert len(d) == 1 and d["row_kind"][0] == 1 and d["dac_p"][0] == 0.0  # only the safe-stop row


def test_signal_during_the_backend_open_stops_it(bindir: Path, short_sc: Path, tmp_path: Path) -> None:
    """SIGTERM while the udp backend retries its HELLO (no server: 2 s of retries) ends them at once."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))  # a silent "server": takes the HELLOs, never answers
    try:
        log = tmp_path / "open.csv"
        rig = start_rig(rig_cmd(bindir, short_sc, log, port=s.getsockname()[1]))
        watch = StderrWatch(rig)
        watch.wait_for("opening backend udp")
        rig.send_signal(signal.SIGTERM)
        rc = rig.wait(timeout=60)
    finally:
        s.close()
    err = watch.text()
    assert rc == 128 + signal.SIGTERM, err[-2000:]
    st = stats(log)
    assert (st["cause"], st["phase"]) == ("signal", "backend_open")


def test_refused_gain_after_the_fail_fast_checks_leaves_no_log(bindir: Path, tmp_path: Path) -> None:
    """The gain check refuses (exit 2): the backend was opened (0 V) and is closed, no period ran, and the log
    heli_rig created is removed again, no stats written: nothing was started."""
    sc = tr.write_scenario(tmp_path / "paper.json", ts=9.9, lock_memory=False, realtime=False)
    log = tmp_path / "refused.csv"
    r = subprocess.run(rig_cmd(bindir, sc, log), capture_output=True, text=True, timeout=120,
                       preexec_fn=shell_defaults)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "refusing:" in r.stderr and "safe stop (0 V written, no period run): refused" in r.stderr
    assert not log.exists() and not Path(str(log) + ".stats.json").exists()


# ------------------------------------------------------------------------- JSON

def test_every_json_the_rig_programs_write_is_strict_json(bindir: Path, tmp_path: Path) -> None:
    """<log>.stats.json and the plant report, through cJSON: parsed strictly, also with extreme values
    (timing.tp = 1e6), a run of zero periods, the gain check's bisection, a path that needs escaping, and the
    report's never-fired watchdog (non-finite times: null)."""
    odd = tmp_path / 'quote" back\\slash\nnewline é'
    odd.mkdir()
    runs: list[tuple[str, Path, list[str]]] = []

    def scen(name: str, **timing: float) -> Path:
        p = tr.write_scenario(tmp_path / f"{name}.json", run_time_s=0.3, lock_memory=False, realtime=False,
                              theta_limit_deg=10.0 if name == "limit" else 60.0)
        sc = json.loads(p.read_text())
        sc["timing"].update(timing)
        p.write_text(json.dumps(sc))
        return p

    runs.append(("tp1e6", scen("tp1e6", tp=1e6, ts=0.5), []))
    runs.append(("tp_tiny", scen("tp_tiny", tp=1e-3, ts=0.0), []))
    runs.append(("limit", scen("limit"), []))  # theta starts at -20 deg: stopped before period 0's write
    runs.append(("override", scen("override", ts=9.9), ["--allow-unsafe-gain"]))
    runs.append(("odd", scen("odd"), []))
    for name, sc, extra in runs:
        log = (odd if name == "odd" else tmp_path) / f"{name}.csv"
        r = subprocess.run(rig_cmd(bindir, sc, log, *extra), capture_output=True, text=True, timeout=120,
                           preexec_fn=shell_defaults)
        assert r.returncode in (0, 1), (name, r.stderr[-2000:])
        st = stats(log)
        assert st["log"] == str(log) and st["exit_code"] == r.returncode
        if name == "limit":
            assert st["periods"] == 0 and st["cause"] == "angle_limit" and st["exec_mean_s"] == 0.0
        if name == "override":
            assert st["unsafe_gain_override"] is True and "ts_max" in st["gain_check"]
    udp_sc = scen("udp")
    plant = Plant(bindir, udp_sc, tmp_path)
    log = tmp_path / "udp.csv"
    try:
        r = subprocess.run(rig_cmd(bindir, udp_sc, log, port=plant.port), capture_output=True, text=True,
                           timeout=120, preexec_fn=shell_defaults)
    finally:
        rep = plant.finish()
    assert r.returncode == 0, r.stderr[-2000:]
    stats(log)
    run = rep["last_run"]
    assert run["watchdog_fired"] is False and run["watchdog_fired_at_s"] is None
    assert run["watchdog_silence_s"] is None  # NaN in C: written as null
