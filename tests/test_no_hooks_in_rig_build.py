"""The test hooks exist only in the test build (CMake ``-DHELI_TEST_HOOKS=ON``, ``rig-test``).

The hooks (heli_rig ``--inject-nan`` and ``HELI_RIG_INJECT_STALL``, heli_plant_server's fault
options, heli_sim's ``--fault-*``) are read from the test build's own ``--help`` ("Test hooks"
section), so this file names none of them. In the builds a user makes (``rig`` for the real rig,
``equiv``) they must not exist: not in getopt_long's table, not in ``--help``, not in the binary at
all; given anyway, a usage error (exit 2); the environment hook is not read.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import pytest
from heli_ptc.tools import exit_codes, harness

from heli_ptc import ROOT

PROGRAMS = ("heli_rig", "heli_plant_server", "heli_sim", "heli_rig_qdouble")
NAME = {"heli_rig_qdouble": "heli_rig"}  # the name a program gives itself (heli_rig on the Quanser test double)
HOOK_SECTION = "\nTest hooks (for the tests; never for a real run):\n"
EXIT = exit_codes.numbers()


def run(cmd: list[str | Path], **kw: object) -> subprocess.CompletedProcess[str]:
    """Run a program, capture its output."""
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=60, **kw)


@pytest.fixture(scope="module")
def hooks_bindir() -> Path:
    """The test build with the hooks."""
    return harness.build("rig-test", targets=PROGRAMS)


@pytest.fixture(scope="module", params=["rig", "equiv"])
def plain_bindir(request: pytest.FixtureRequest) -> Path:
    """A build without the hooks: the rig build, and the equivalence build."""
    return harness.build(request.param, targets=PROGRAMS)


def hook_section(help_text: str) -> str:
    """The "Test hooks" section of a --help text ("" when there is none)."""
    if HOOK_SECTION not in help_text:
        return ""
    return help_text.split(HOOK_SECTION, 1)[1].split("\nExit status:", 1)[0]


def hooks_of(hooks_bindir: Path, prog: str) -> tuple[list[str], list[str]]:
    """The hook options (long names) and hook environment variables the test build's --help lists."""
    r = run([hooks_bindir / prog, "--help"])
    assert r.returncode == EXIT["OK"], r.stderr
    section = hook_section(r.stdout)
    return re.findall(r"^ {6}--([a-z][a-z-]*)", section, flags=re.M), re.findall(r"\b(HELI_[A-Z_]+)=", section)


@pytest.fixture(scope="module")
def hooks(hooks_bindir: Path) -> dict[str, tuple[list[str], list[str]]]:
    """{program: (hook options, hook environment variables)} of the test build."""
    return {p: hooks_of(hooks_bindir, p) for p in PROGRAMS}


def test_the_test_build_has_the_hooks(hooks_bindir: Path, hooks: dict[str, tuple[list[str], list[str]]]) -> None:
    """The control for the checks below: each program lists its hooks, accepts them, has their names."""
    for prog, (opts, _) in hooks.items():
        assert opts, f"{prog}: no test hooks in the rig-test build's --help"
        listed = run([hooks_bindir / prog, "--list-options"]).stdout.split("\n")
        data = (hooks_bindir / prog).read_bytes()
        for o in opts:
            assert f"--{o} ARG" in listed, (prog, o)
            assert o.encode() in data, (prog, o)
    assert hooks["heli_rig"][1] == ["HELI_RIG_INJECT_STALL"]
    assert b"HELI_RIG_INJECT_STALL" in (hooks_bindir / "heli_rig").read_bytes()
    v = run([hooks_bindir / "heli_rig", "--version"]).stdout
    assert v.startswith("heli_rig (heli-ptc), build rig with test hooks"), v


@pytest.mark.parametrize("prog", PROGRAMS)
def test_no_hook_in_the_table_the_help_or_the_binary(plain_bindir: Path, prog: str,
                                                      hooks: dict[str, tuple[list[str], list[str]]]) -> None:
    opts, env = hooks[prog]
    listed = run([plain_bindir / prog, "--list-options"])
    assert listed.returncode == EXIT["OK"]
    names = {ln.split()[0].lstrip("-") for ln in listed.stdout.splitlines() if ln.startswith("--")}
    assert names and not names & set(opts), f"{plain_bindir.name}/{prog} has the test hooks {names & set(opts)}"
    h = run([plain_bindir / prog, "--help"]).stdout
    assert "Test hooks" not in h and not any(f"--{o}" in h for o in opts), h
    data = (plain_bindir / prog).read_bytes()
    for name in (*opts, *env):
        assert name.encode() not in data, f"{plain_bindir.name}/{prog}: '{name}' is in the binary"
    name = NAME.get(prog, prog)
    v = run([plain_bindir / prog, "--version"]).stdout
    assert v.startswith(f"{name} (heli-ptc), build ") and "test hooks" not in v, v
    for o in opts:  # given anyway: an unknown option, exit 2
        r = run([plain_bindir / prog, f"--{o}", "5", ROOT / "scenarios" / "paper.json"])
        assert r.returncode == EXIT["USAGE"], (o, r.returncode, r.stderr)
        assert r.stderr.splitlines() == [f"{name}: unknown option '--{o}' (see {name} --help)"], r.stderr


@pytest.fixture(scope="module")
def ts0(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """paper.json with timing.ts = 0 (the gain check: one short run), deadlines not a stop (a loaded machine)."""
    d = json.loads((ROOT / "scenarios" / "paper.json").read_text())
    d["timing"]["ts"] = 0.0
    # what is tested is the hook's environment variable, not the deadlines: a 0.05 s run on a loaded CI core can
    # miss 10 in a row (seen: 41 ms of wake-up latency), which is heli_rig's overrun stop, exit 1
    d.setdefault("rig", {})["max_overrun_streak"] = 100000
    p = tmp_path_factory.mktemp("nohooks") / "ts0.json"
    p.write_text(json.dumps(d))
    return p


def test_the_environment_hook_is_not_read(plain_bindir: Path, hooks_bindir: Path, ts0: Path,
                                          hooks: dict[str, tuple[list[str], list[str]]]) -> None:
    """A malformed HELI_RIG_INJECT_STALL: a usage error where the hook exists, ignored (a normal run) where not."""
    env = {**os.environ, **{name: "not-K:MS" for name in hooks["heli_rig"][1]}}
    cmd = ["--run-time", "0.05", "--no-realtime", ts0]
    r = run([hooks_bindir / "heli_rig", *cmd], env=env)
    assert r.returncode == EXIT["USAGE"] and "HELI_RIG_INJECT_STALL" in r.stderr, r.stderr
    r = run([plain_bindir / "heli_rig", *cmd], env=env)
    assert r.returncode == EXIT["OK"] and "HELI_RIG_INJECT_STALL" not in r.stderr, r.stderr


def test_the_hooks_are_refused_with_the_quanser_sdk(tmp_path: Path) -> None:
    """SAFETY: configuring the hooks together with the real Quanser backend fails."""
    r = subprocess.run(["cmake", "-S", ROOT / "harness", "-B", tmp_path / "b", *harness.CMAKE_ARGS["rig-test"],
                        f"-DQUANSER_SDK_DIR={tmp_path}"], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "HELI_TEST_HOOKS=ON and QUANSER_SDK_DIR" in " ".join(r.stderr.split()), r.stderr[-2000:]
