"""Configure and build the C harness with CMake, and run its simulator.

``build("equiv")`` is the equivalence build the tests use (``-O2
-ffp-contract=off``, bit-identical to the CasADi evaluator); ``build("rig")``
is the rig build, the one for the real rig; ``build("rig-test")`` is the rig
build with the test hooks compiled in (CMake ``-DHELI_TEST_HOOKS=ON``: fault
injection such as ``heli_rig --inject-nan``), for the tests only. Each lives
under ``build/harness-<config>/`` (an installed package: under its per-user
cache, :func:`heli_ptc.build_dir`); a second call is quick (a cached
configure, then CMake's own up-to-date check; the manifest check re-runs
whenever a generated file or ``manifest.json`` changed).

Usage from the command line::

    python -m heli_ptc.tools.harness [equiv|rig|rig-test]   # prints the binary directory
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from heli_ptc.tools import exit_codes

import heli_ptc
from heli_ptc import ROOT

HARNESS = ROOT / "harness"
#: The CMake cache settings of each configuration. Every configuration names ``HELI_TEST_HOOKS``
#: explicitly, so a build directory never keeps the hooks from an earlier configure.
CMAKE_ARGS: dict[str, tuple[str, ...]] = {
    "equiv": ("-DHELI_BUILD=equiv", "-DHELI_TEST_HOOKS=OFF"),
    "rig": ("-DHELI_BUILD=rig", "-DHELI_TEST_HOOKS=OFF"),
    "rig-test": ("-DHELI_BUILD=rig", "-DHELI_TEST_HOOKS=ON"),  # TEST ONLY: the hooks; never for the real rig
}
CONFIGS: tuple[str, ...] = tuple(CMAKE_ARGS)

#: Exit codes of heli_sim (their one home: harness/include/heli_exit.h, read by tools/exit_codes.py).
EXIT_OK, EXIT_RUNTIME, EXIT_USAGE = (exit_codes.numbers()[k] for k in ("OK", "FAILURE", "USAGE"))


class HarnessBuildError(RuntimeError):
    """CMake configure or build failed; the message has CMake's output."""


def _run(cmd: Sequence[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(cmd), capture_output=True, text=True)


def build(config: str = "equiv", build_dir: Path | None = None, generated_dir: Path | None = None,
          targets: Sequence[str] = (), jobs: int | None = None) -> Path:
    """Configure (first time) and build the harness; return the binary directory.

    Parameters
    ----------
    config : str
        ``"equiv"`` (tests; bit-identical to CasADi), ``"rig"`` (the real rig: no test hooks) or
        ``"rig-test"`` (the rig build with the test hooks, for the tests).
    build_dir : Path, optional
        Binary directory (default ``build/harness-<config>``, from
        :func:`heli_ptc.build_dir`).
    generated_dir : Path, optional
        The ``generated/`` to build from (CMake ``HELI_GENERATED_DIR``;
        default the repository's).
    targets : sequence of str
        CMake targets (default: all).
    jobs : int, optional
        Parallel jobs (default: the number of CPUs).

    Returns
    -------
    Path
        The binary directory holding ``heli_sim`` and ``heli_test_scenario``.

    Raises
    ------
    HarnessBuildError
        If CMake is missing or configuring/building fails.
    """
    if config not in CONFIGS:
        raise ValueError(f"config must be one of {CONFIGS}, got {config!r}")
    cmake = shutil.which("cmake")
    if cmake is None:
        raise HarnessBuildError("cmake not found: run tools/bootstrap.sh")
    bdir = Path(build_dir) if build_dir is not None else heli_ptc.build_dir(f"harness-{config}")
    args = list(CMAKE_ARGS[config])
    if generated_dir is not None:
        args.append(f"-DHELI_GENERATED_DIR={Path(generated_dir).resolve()}")
    cmd = [cmake, "--build", str(bdir), "-j", str(jobs or os.cpu_count() or 2)]
    for t in targets:
        cmd += ["--target", t]
    with _exclusive(bdir):  # two processes (pytest-xdist workers, two shells) share a build dir
        # Configure every time (about 0.3 s when cached): it also picks up files
        # that appeared since, such as harness/cmake/rig.cmake (an OPTIONAL include).
        r = _run([cmake, "-S", str(HARNESS), "-B", str(bdir), *args])
        if r.returncode != 0:
            raise HarnessBuildError(f"cmake configure failed ({bdir}):\n{r.stdout}\n{r.stderr}")
        r = _run(cmd)
        if r.returncode != 0:
            raise HarnessBuildError(f"cmake build failed ({bdir}):\n{r.stdout}\n{r.stderr}")
    return bdir


@contextlib.contextmanager
def _exclusive(bdir: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``<bdir>.lock`` (fcntl) while configuring and building ``bdir``."""
    bdir.parent.mkdir(parents=True, exist_ok=True)
    with open(bdir.parent / f"{bdir.name}.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def sim_path(config: str = "equiv") -> Path:
    """Path of the (built) simulator binary.

    Parameters
    ----------
    config : str
        Build configuration.

    Returns
    -------
    Path
        ``heli_sim`` of :func:`build`'s directory.
    """
    return build(config) / "heli_sim"


def run_sim(scenario: str | Path, out: str | Path | None = None, *extra: str,
            config: str = "equiv") -> subprocess.CompletedProcess[str]:
    """Run ``heli_sim`` on a scenario.

    Parameters
    ----------
    scenario : str or Path
        Scenario JSON file.
    out : str or Path, optional
        CSV output (``-o``); none: standard output.
    *extra : str
        Further options (``--decimate``, ``--t-end``, ``--mode``, ``--dump-vectors``).
    config : str
        Build configuration.

    Returns
    -------
    subprocess.CompletedProcess
        With ``returncode``, ``stdout`` and ``stderr`` (text).
    """
    cmd = [str(sim_path(config)), str(scenario)]
    if out is not None:
        cmd += ["-o", str(out)]
    return _run([*cmd, *extra])


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: build a configuration and print its binary directory.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``): configurations to build.

    Returns
    -------
    int
        Exit status.
    """
    configs = list(argv if argv is not None else sys.argv[1:]) or ["equiv"]
    if configs[0] in ("-h", "--help"):
        print(f"usage: python -m heli_ptc.tools.harness [{'|'.join(CONFIGS)} ...]\n\n"
              "Build the C harness configurations (default equiv) and print each binary directory.\n\n"
              "exit codes:\n  0  built\n  1  cmake missing, configure or build failed, or an unknown configuration")
        return 0
    for c in configs:
        try:
            print(build(c))
        except (HarnessBuildError, ValueError) as e:
            print(f"harness: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
