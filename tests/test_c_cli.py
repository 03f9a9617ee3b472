"""The command line of every C program (harness/include/heli_cli.h, heli_exit.h).

For each of heli_sim, heli_rig, heli_plant_server and heli_test_scenario:
``--help`` exits 0 and names every option the parser accepts (the list comes
from the program itself, ``--list-options``, which prints getopt_long's table;
each listed option is then fed to the parser to show it really is one) and
every exit status of heli_exit.h with its meaning; each documented exit status
is provoked once, on cheap inputs (tiny run times, small scenarios in tmp).
"""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
from pathlib import Path

import pytest
from heli_ptc.tools import exit_codes, harness

from heli_ptc import ROOT

PROGRAMS = ("heli_sim", "heli_rig", "heli_plant_server", "heli_test_scenario")
EXIT = exit_codes.numbers()
PAPER = ROOT / "scenarios" / "paper.json"
COMMON = ("help", "version", "list-options")  # every program's, handled by heli_cli itself


@pytest.fixture(scope="module")
def bindir() -> Path:
    """The equivalence build of the four programs."""
    return harness.build("equiv", targets=PROGRAMS)


@pytest.fixture(scope="module")
def hooks_bindir() -> Path:
    """The test build with the test hooks (``rig-test``): the exit statuses provoked through a hook."""
    return harness.build("rig-test", targets=("heli_sim", "heli_rig"))


def run(cmd: list[str], timeout: float = 60.0, **kw: object) -> subprocess.CompletedProcess[str]:
    """Run a program, capture its output."""
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)


@pytest.fixture(scope="module")
def ts0(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """paper.json with timing.ts = 0: a gain the rig's 1 kHz loop carries (its gain check: one short run)."""
    d = json.loads(PAPER.read_text())
    d["timing"]["ts"] = 0.0
    p = tmp_path_factory.mktemp("cli") / "ts0.json"
    p.write_text(json.dumps(d))
    return p


@pytest.fixture(scope="module")
def bad_json(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("cli") / "bad.json"
    p.write_text("{ not json")
    return p


def listed_options(bindir: Path, prog: str) -> tuple[dict[str, bool], list[str]]:
    """The options of getopt_long's table: {long name: takes a value}, and the short letters."""
    r = run([bindir / prog, "--list-options"])
    assert r.returncode == EXIT["OK"], r.stderr
    longs, shorts = {}, []
    for line in r.stdout.splitlines():
        m = re.fullmatch(r"--([a-z][a-z0-9-]*) (ARG|FLAG)", line)
        if m:
            longs[m.group(1)] = m.group(2) == "ARG"
        else:
            m = re.fullmatch(r"-([A-Za-z])", line)
            assert m, f"{prog} --list-options: unexpected line {line!r}"
            shorts.append(m.group(1))
    return longs, shorts


def help_sections(text: str) -> tuple[str, dict[str, str]]:
    """The help before "Exit status:", and that section's rows {"2": meaning, "128+N": meaning}.

    A row starts with its status at column 2; its continuation lines are indented further.
    """
    head, sep, tail = text.partition("\nExit status:\n")
    assert sep, "no 'Exit status:' section"
    rows: dict[str, str] = {}
    code = None
    for line in tail.splitlines():
        m = re.fullmatch(r"  (\d+(?:\+N)?) +(\S.*)", line)
        if m:
            code = m.group(1)
            rows[code] = m.group(2)
        else:
            assert code and line.startswith("   ") and line.strip(), f"unexpected exit-status line {line!r}"
            rows[code] += " " + line.strip()
    return head, rows


# ------------------------------------------------------------------ the exit-status table

def test_the_exit_table_parses_whole() -> None:
    text = exit_codes.HEADER.read_text()
    rows = exit_codes.table()
    assert len(rows) == text.count('  X("'), "a row of HELI_EXIT_TABLE the parser does not read"
    assert set(exit_codes.programs()) == set(PROGRAMS)
    assert {"OK", "FAILURE", "USAGE", "SIGNAL_BASE"} <= set(EXIT)
    assert len(set(EXIT.values())) == len(EXIT)
    with pytest.raises(KeyError, match="program: 'heli_nope'"):
        exit_codes.for_program("heli_nope")


# ------------------------------------------------------------------ --help, --list-options, --version

@pytest.mark.parametrize("prog", PROGRAMS)
def test_help_names_every_option_and_exit_status(bindir: Path, prog: str) -> None:
    r = run([bindir / prog, "--help"])
    assert r.returncode == EXIT["OK"] and r.stderr == "", r.stderr
    assert r.stdout.startswith(f"usage: {prog} ")
    head, statuses = help_sections(r.stdout)
    longs, shorts = listed_options(bindir, prog)
    assert set(COMMON) <= set(longs) and "h" in shorts
    for name, takes_value in longs.items():
        if takes_value:
            assert re.search(rf"--{name}=\S", head), f"{prog} --help: no '--{name}=VALUE'"
        else:
            assert re.search(rf"--{name}(\s|$)", head), f"{prog} --help: no '--{name}'"
    for c in shorts:
        assert re.search(rf"-{c}, --[a-z]", head), f"{prog} --help: no '-{c}, --...'"
    want = {f"{k}+N" if k == EXIT["SIGNAL_BASE"] else str(k): v for k, v in exit_codes.for_program(prog).items()}
    assert statuses == want, f"{prog} --help: the exit statuses differ from heli_exit.h"


@pytest.mark.parametrize("prog", PROGRAMS)
def test_every_listed_option_is_one_the_parser_takes(bindir: Path, prog: str) -> None:
    """A value option without its value, a flag with one: the parser's own message naming it, exit 2."""
    longs, shorts = listed_options(bindir, prog)
    for name, takes_value in longs.items():
        if name in COMMON:
            continue
        arg = f"--{name}" if takes_value else f"--{name}=1"
        r = run([bindir / prog, arg])
        want = f"option '--{name}' {'needs a value' if takes_value else 'takes no value'}"
        assert r.returncode == EXIT["USAGE"] and want in r.stderr, (arg, r.returncode, r.stderr)
        assert len(r.stderr.splitlines()) == 1, r.stderr
    for c in shorts:
        if c != "h":
            r = run([bindir / prog, f"-{c}"])
            assert r.returncode == EXIT["USAGE"] and f"option '-{c}' needs a value" in r.stderr, r.stderr


@pytest.mark.parametrize("prog", PROGRAMS)
@pytest.mark.parametrize("arg", ["--no-such-option", "-Z", "--no-such-option=3"])
def test_unknown_option_is_one_line_naming_it(bindir: Path, prog: str, arg: str) -> None:
    r = run([bindir / prog, PAPER, arg])
    assert r.returncode == EXIT["USAGE"], (r.returncode, r.stderr)
    assert r.stderr.splitlines() == [f"{prog}: unknown option '{arg.split('=')[0]}' (see {prog} --help)"]
    assert r.stdout == ""


@pytest.mark.parametrize(("prog", "typed", "full"), [("heli_rig", "--allow", "--allow-unsafe-gain"),
                                                   ("heli_sim", "--t-e=1", "--t-end"),
                                                   ("heli_plant_server", "--watchdog", "--watchdog-periods")])
def test_abbreviated_options_are_refused(bindir: Path, ts0: Path, prog: str, typed: str, full: str) -> None:
    """getopt_long would take a unique prefix; the programs do not (a prefix must not switch on a safety override)."""
    r = run([bindir / prog, ts0, typed, "5"])
    assert r.returncode == EXIT["USAGE"], r.stderr
    name = typed.split("=")[0]
    assert r.stderr.splitlines() == [f"{prog}: option '{name}': write it out, '{full}' (see {prog} --help)"]


@pytest.mark.parametrize("prog", PROGRAMS)
def test_version_names_the_generated_code(bindir: Path, prog: str) -> None:
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    r = run([bindir / prog, "--version"])
    assert r.returncode == EXIT["OK"], r.stderr
    assert r.stdout.startswith(f"{prog} (heli-ptc), build equiv\n")
    assert manifest["input_hash"] in r.stdout and f"casadi {manifest['casadi']}" in r.stdout


def test_values_as_next_argument_or_after_equals_and_operands_anywhere(bindir: Path, tmp_path: Path) -> None:
    sim = bindir / "heli_sim"
    forms = ([PAPER, "--dump-vectors", "--t-end", "0.25"], [PAPER, "--dump-vectors", "--t-end=0.25"],
             ["--t-end=0.25", "--dump-vectors", PAPER], ["--dump-vectors", "--t-end", "0.25", "--", PAPER])
    for args in forms:
        r = run([sim, *args])
        assert r.returncode == EXIT["OK"], (args, r.stderr)
        assert json.loads(r.stdout)["t_end"] == 0.25, args
    for args in (["-o", tmp_path / "a.csv"], [f"-o{tmp_path / 'b.csv'}"], [f"--output={tmp_path / 'c.csv'}"]):
        r = run([sim, PAPER, "--t-end", "0.002", *args])
        assert r.returncode == EXIT["OK"], (args, r.stderr)
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text() == (tmp_path / "c.csv").read_text()
    r = run([sim, PAPER, PAPER])
    assert r.returncode == EXIT["USAGE"] and "more than one scenario" in r.stderr
    r = run([sim, "--t-end", "-1", PAPER])  # a value may start with '-'; this one is out of range
    assert r.returncode == EXIT["USAGE"] and r.stderr.startswith("heli_sim: --t-end: expected"), r.stderr


# ------------------------------------------------------------------ every documented exit status, once

def test_heli_sim_exit_statuses(hooks_bindir: Path, bad_json: Path, tmp_path: Path) -> None:
    sim = hooks_bindir / "heli_sim"
    assert run([sim, PAPER, "--dump-vectors"]).returncode == EXIT["OK"]
    r = run([sim, PAPER, "--t-end", "0.05", "--fault-nan-at", "0.01", "-o", tmp_path / "x.csv"])
    assert r.returncode == EXIT["FAILURE"] and "non-finite" in r.stderr, r.stderr
    r = run([sim, bad_json])
    assert r.returncode == EXIT["USAGE"] and r.stderr.startswith("heli_sim: "), r.stderr
    assert set(exit_codes.for_program("heli_sim")) == {EXIT["OK"], EXIT["FAILURE"], EXIT["USAGE"]}


def test_heli_rig_exit_statuses(hooks_bindir: Path, ts0: Path, tmp_path: Path) -> None:
    rig = hooks_bindir / "heli_rig"
    r = run([rig, ts0, "--run-time", "0.05", "--no-realtime"])
    assert r.returncode == EXIT["OK"] and "run time 0.05 s reached" in r.stderr, r.stderr
    r = run([rig, ts0, "--run-time=0.05", "--no-realtime", "--inject-nan", "5"])
    assert r.returncode == EXIT["FAILURE"] and "safe stop" in r.stderr, r.stderr
    r = run([rig, PAPER, "--run-time", "0.05", "--no-realtime", "--log", tmp_path / "refused.csv"])
    assert r.returncode == EXIT["USAGE"] and "refusing" in r.stderr, r.stderr  # t_s = 9.9 s: not carried
    assert not (tmp_path / "refused.csv").exists()
    # a stop signal during start-up (the gain check): 128 + N, after the handlers are in place
    p = subprocess.Popen([str(rig), str(PAPER), "--run-time", "60", "--no-realtime"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    try:
        for line in p.stderr:
            if "gain check running" in line:
                p.send_signal(signal.SIGTERM)
                break
        p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == EXIT["SIGNAL_BASE"] + signal.SIGTERM
    assert set(exit_codes.for_program("heli_rig")) == {EXIT["OK"], EXIT["FAILURE"], EXIT["USAGE"],
                                                      EXIT["SIGNAL_BASE"]}


def test_heli_plant_server_exit_statuses(bindir: Path, bad_json: Path) -> None:
    srv = bindir / "heli_plant_server"
    p = subprocess.Popen([str(srv), str(PAPER), "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        assert "listening on 127.0.0.1:" in p.stdout.readline()
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == EXIT["OK"]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:  # the port is in use: bind fails
        taken.bind(("127.0.0.1", 0))
        r = run([srv, PAPER, "--port", str(taken.getsockname()[1])])
    assert r.returncode == EXIT["FAILURE"] and "bind 127.0.0.1:" in r.stderr, r.stderr
    r = run([srv, bad_json])
    assert r.returncode == EXIT["USAGE"] and r.stderr.startswith("heli_plant_server: "), r.stderr
    assert set(exit_codes.for_program("heli_plant_server")) == {EXIT["OK"], EXIT["FAILURE"], EXIT["USAGE"]}


def test_heli_test_scenario_exit_statuses(bindir: Path, ts0: Path) -> None:
    prog = bindir / "heli_test_scenario"
    r = run([prog, PAPER])
    assert r.returncode == EXIT["OK"] and r.stdout.endswith("ok\n"), r.stdout
    r = run([prog, ts0])  # not the default scenario: its vectors differ
    assert r.returncode == EXIT["FAILURE"] and "FAIL pc[" in r.stdout, r.stdout
    r = run([prog, PAPER, "--batch"])
    assert r.returncode == EXIT["USAGE"] and "give one of" in r.stderr, r.stderr
    r = run([prog, "--repr", "-1.5", "0.1"])  # after --repr every argument is a number
    assert r.returncode == EXIT["OK"] and r.stdout == "-1.5\n0.1\n", (r.stdout, r.stderr)
    assert set(exit_codes.for_program("heli_test_scenario")) == {EXIT["OK"], EXIT["FAILURE"], EXIT["USAGE"]}
