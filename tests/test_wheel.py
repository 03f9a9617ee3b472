"""The installable package: sdist and wheel, installed into a fresh environment outside the checkout.

The wheel and the sdist are built with ``python -m build --no-isolation`` (the
sdist first, the wheel from the sdist) from a copy of the checkout's files
(``git ls-files``: tracked and untracked-not-ignored), so the build's own
``build/`` and ``*.egg-info`` never land in the checkout; a second wheel is
built straight from that tree to show the sdist builds the same wheel.

The fresh environment is ``python -m venv --without-pip`` in a temporary
directory; the wheel is installed into it normally (not editable) by the dev
environment's pip (``pip --python``). To keep the suite fast and working
offline, the wheel's DEPENDENCIES (casadi, numpy, ...) come from the dev
environment through one ``.pth`` line naming its site-packages; that line adds
the directory after the environment's own site-packages, and the directory's
own ``.pth`` files (such as the dev environment's editable install) are not
processed, so ``heli_ptc`` is the installed wheel's (asserted).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

import heli_ptc
from heli_ptc import ROOT

pytestmark = pytest.mark.slow  # a long file: started first (tests/conftest.py)

needs_git = pytest.mark.skipif(not (ROOT / ".git").exists(), reason="needs a git checkout (git ls-files)")

VERSION = heli_ptc.__version__
WHEEL_NAME = f"heli_ptc-{VERSION}-py3-none-any.whl"
SDIST_NAME = f"heli_ptc-{VERSION}.tar.gz"
#: What the installed toolchain reads at run time (repository paths).
RUNTIME_DIRS = ("generated", "harness", "scenarios")
RUNTIME_FILES = ("codegen/options.json",)


def _git_files(*paths: str) -> list[str]:
    r = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z", "--", *paths], cwd=ROOT,
                       capture_output=True, check=True)
    return sorted(p for p in r.stdout.decode().split("\0") if p and (ROOT / p).is_file())


def _checkout_state() -> str:
    """Tracked files' changes and the untracked, not ignored files of the checkout (``git status``).

    Ignored paths (build/, out/, caches) are left out: under pytest-xdist other
    tests build there at the same time; the installed package does not know the
    checkout's path at all.
    """
    r = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT, capture_output=True,
                       text=True, check=True)
    return r.stdout


def _tree_state(root: Path, skip: tuple[str, ...] = ()) -> dict[str, tuple[int, int]]:
    """(size, mtime_ns) of every file below ``root``, by relative path (``skip``: top-level names)."""
    state = {}
    for dirpath, dirnames, filenames in os.walk(root):
        if Path(dirpath) == root:
            dirnames[:] = [d for d in dirnames if d not in skip]
        for f in filenames:
            p = Path(dirpath) / f
            st = p.lstat()
            state[p.relative_to(root).as_posix()] = (st.st_size, st.st_mtime_ns)
    return state


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None,
         timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


# ------------------------------------------------------------ where things are written --

def test_checkout_keeps_build_and_out_in_the_repository() -> None:
    assert heli_ptc.CHECKOUT and ROOT == Path(__file__).resolve().parent.parent
    assert heli_ptc.build_dir("harness-equiv") == ROOT / "build" / "harness-equiv"
    assert heli_ptc.out_dir() == ROOT / "out"
    heli_ptc.require_checkout("generate", "unused")   # no error in a checkout


def test_cache_root_env_override_then_xdg_then_home(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(heli_ptc.CACHE_ENV, str(tmp_path / "mine"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert heli_ptc.cache_root() == tmp_path / "mine"
    monkeypatch.delenv(heli_ptc.CACHE_ENV)
    assert heli_ptc.cache_root() == tmp_path / "xdg" / "heli-ptc"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/dir")           # not absolute: ignored (XDG spec)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert heli_ptc.cache_root() == tmp_path / "home" / ".cache" / "heli-ptc"


def test_install_key_names_version_and_changes_with_generated(monkeypatch: pytest.MonkeyPatch,
                                                              tmp_path: Path) -> None:
    key = heli_ptc.install_key()
    assert key.startswith(f"{VERSION}-") and len(key) == len(VERSION) + 13
    (tmp_path / "generated").mkdir()
    (tmp_path / "generated" / "manifest.json").write_text('{"input_hash": "sha256:00"}')
    monkeypatch.setattr(heli_ptc, "ROOT", tmp_path)
    other = heli_ptc.install_key()
    (tmp_path / "generated" / "manifest.json").write_text('{"input_hash": "sha256:01"}')
    assert len({key, other, heli_ptc.install_key()}) == 3


def test_installed_layout_uses_the_cache_and_the_cwd(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(heli_ptc, "CHECKOUT", False)
    monkeypatch.setenv(heli_ptc.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    assert heli_ptc.build_dir("pyext") == tmp_path / "cache" / heli_ptc.install_key() / "pyext"
    assert heli_ptc.out_dir() == tmp_path / "out"
    with pytest.raises(heli_ptc.NotACheckoutError, match=r"generate: refused in an installed heli-ptc .*: why"):
        heli_ptc.require_checkout("generate", "why")


# ------------------------------------------------------------ the distributions --

@pytest.fixture(scope="module")
def checkout_before() -> str:
    return _checkout_state()


@pytest.fixture(scope="module")
def dists(tmp_path_factory: pytest.TempPathFactory, checkout_before: str) -> dict[str, Path]:
    """The sdist, the wheel built from it, and a wheel built straight from the source tree."""
    base = tmp_path_factory.mktemp("dist")
    src = base / "src"
    src.mkdir()
    for rel in _git_files():
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        (src / rel).write_bytes((ROOT / rel).read_bytes())
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = _run([sys.executable, "-m", "build", "--no-isolation", "-o", str(base / "from-sdist"), str(src)], base, env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    r = _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w",
              str(base / "from-tree"), str(src)], base, env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return {"sdist": base / "from-sdist" / SDIST_NAME, "wheel": base / "from-sdist" / WHEEL_NAME,
            "tree_wheel": base / "from-tree" / WHEEL_NAME}


def _wheel_members(whl: Path) -> dict[str, str]:
    with zipfile.ZipFile(whl) as z:
        return {n: hashlib.sha256(z.read(n)).hexdigest() for n in z.namelist() if not n.endswith("/")}


@needs_git
def test_wheel_top_level_is_only_the_package(dists: dict[str, Path]) -> None:
    tops = {n.split("/")[0] for n in _wheel_members(dists["wheel"])}
    assert tops == {"heli_ptc", f"heli_ptc-{VERSION}.dist-info"}


@needs_git
def test_wheel_carries_the_runtime_files_inside_the_package(dists: dict[str, Path]) -> None:
    names = set(_wheel_members(dists["wheel"]))
    want = _git_files(*RUNTIME_DIRS) + list(RUNTIME_FILES)
    assert "generated/manifest.json" in want and "harness/CMakeLists.txt" in want   # the listing itself works
    missing = [p for p in want if f"heli_ptc/{p}" not in names]
    assert not missing, f"not in the wheel: {missing}"
    for pkg in ("models", "codegen", "tools"):
        for p in _git_files(pkg):
            if p.endswith(".py"):
                assert f"heli_ptc/{p}" in names, p
    with zipfile.ZipFile(dists["wheel"]) as z:
        eps = z.read(f"heli_ptc-{VERSION}.dist-info/entry_points.txt").decode()
    assert "heli = heli_ptc.tools.heli:main" in eps


@needs_git
def test_sdist_builds_the_same_wheel(dists: dict[str, Path]) -> None:
    assert _wheel_members(dists["wheel"]) == _wheel_members(dists["tree_wheel"])


@needs_git
def test_sdist_contains_generated_and_harness(dists: dict[str, Path]) -> None:
    with tarfile.open(dists["sdist"]) as t:
        names = {n.split("/", 1)[1] for n in t.getnames() if "/" in n}
        manifest = json.load(io.TextIOWrapper(t.extractfile(f"heli_ptc-{VERSION}/generated/manifest.json")))
    want = _git_files("generated", "harness", "scenarios", "models", "codegen", "tools", "heli_ptc")
    assert "generated/manifest.json" in want and "harness/CMakeLists.txt" in want
    assert [p for p in want if p not in names] == []
    assert [o for o in manifest["outputs"] if f"generated/{o}" not in names] == []


# ------------------------------------------------------------ the installed package --

@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory, dists: dict[str, Path]) -> dict:
    """A fresh environment outside the checkout with the wheel installed, and a clean run environment."""
    base = tmp_path_factory.mktemp("venv")
    assert ROOT not in base.resolve().parents
    env_dir = base / "env"
    r = _run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], base)
    assert r.returncode == 0, r.stderr
    py = env_dir / "bin" / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], base)
                .stdout.strip())
    dev_site = Path(sysconfig.get_paths()["purelib"]).resolve()
    (site / "heli-ptc-test-deps.pth").write_text(f"{dev_site}\n")
    r = _run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(dists["wheel"])],
             base)
    assert r.returncode == 0, r.stdout + r.stderr
    work = base / "work"
    work.mkdir()
    run_env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", heli_ptc.CACHE_ENV, "VIRTUAL_ENV")}
    run_env["XDG_CACHE_HOME"] = str(base / "cache")
    run_env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{run_env.get('PATH', '')}"
    return {"py": py, "heli": env_dir / "bin" / "heli", "site": site, "work": work, "env": run_env,
            "cache": base / "cache", "site_before": _tree_state(site)}


def _checkout_subcommands() -> list[str]:
    import argparse

    from heli_ptc.tools.heli import make_parser

    sub = next(a for a in make_parser()._actions if isinstance(a, argparse._SubParsersAction))
    names = list(sub.choices)
    assert {"generate", "check", "build", "sim", "demo"} <= set(names)
    return names


def _heli(venv: dict, *args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return _run([str(venv["heli"]), *args], venv["work"], venv["env"], timeout)


@needs_git
def test_installed_import_root_is_inside_site_packages(venv: dict) -> None:
    code = ("import heli_ptc, json; print(json.dumps({'root': str(heli_ptc.ROOT), 'file': heli_ptc.__file__, "
            "'checkout': heli_ptc.CHECKOUT, 'build': str(heli_ptc.build_dir()), 'out': str(heli_ptc.out_dir())}))")
    r = _run([str(venv["py"]), "-c", code], venv["work"], venv["env"])
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    site = venv["site"].resolve()
    assert Path(got["root"]) == site / "heli_ptc"
    assert Path(got["file"]).resolve() == site / "heli_ptc" / "__init__.py"
    assert got["checkout"] is False
    assert Path(got["build"]).parent == venv["cache"] / "heli-ptc"
    assert Path(got["out"]) == venv["work"].resolve() / "out"


@needs_git
def test_installed_help_lists_every_subcommand(venv: dict) -> None:
    r = _heli(venv, "--help")
    m = _run([str(venv["py"]), "-m", "heli_ptc", "--help"], venv["work"], venv["env"])
    for out in (r, m):
        assert out.returncode == 0, out.stderr
        listed = re.search(r"\{([\w,]+)\}", out.stdout)
        assert listed is not None, out.stdout
        assert listed.group(1).split(",") == _checkout_subcommands()


@needs_git
def test_installed_check_passes(venv: dict) -> None:
    r = _heli(venv, "check")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "generated/ matches models/" in r.stdout


@needs_git
def test_installed_generate_refuses_and_writes_nothing(venv: dict) -> None:
    r = _heli(venv, "generate")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "refused in an installed heli-ptc" in r.stderr and "checkout" in r.stderr


@needs_git
def test_installed_sim_of_the_packaged_paper_scenario(venv: dict) -> None:
    r = _heli(venv, "sim", "--t-end", "0.2", "--format", "csv")
    assert r.returncode == 0, r.stdout + r.stderr
    csv = venv["work"] / "out" / "paper+t_end-0.2" / "sim.csv"
    assert csv.is_file(), r.stdout
    rows = csv.read_text().splitlines()
    assert rows[0].startswith("t,") and len(rows) > 2
    assert abs(float(rows[-1].split(",")[0]) - 0.2) < 1e-9
    # the C build went to the per-user cache
    builds = list((venv["cache"] / "heli-ptc").glob(f"{VERSION}-*/harness-equiv/heli_sim"))
    assert len(builds) == 1, builds


@needs_git
def test_installed_demo_quick(venv: dict) -> None:
    if "--quick" not in _heli(venv, "demo", "--help").stdout:
        pytest.skip("heli demo --quick does not exist yet (issue 14, the CLI's work); the sim above stands in")
    r = _heli(venv, "demo", "--quick")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert list((venv["work"] / "out").rglob("report.md"))


@needs_git
def test_installed_python_api_example_runs_outside_the_checkout(venv: dict) -> None:
    """The README's "Python API" block, run by the installed package's Python from a directory outside the checkout."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, "no ```python block in the README's Python API section"
    work = venv["work"] / "api-example"
    work.mkdir()
    r = _run([str(venv["py"]), "-c", m.group(1)], work, {**venv["env"], "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert (work / "tracking.png").stat().st_size > 1000
    assert re.search(r"500 Hz carries t_s <= \d\.\d{3} s", r.stdout), r.stdout


@needs_git
def test_installed_runs_wrote_nothing_into_site_packages_or_the_checkout(venv: dict,
                                                                         checkout_before: str) -> None:
    # runs after the tests above (pytest keeps file order)
    after = _tree_state(venv["site"])
    before = venv["site_before"]
    assert sorted(set(after) - set(before)) == []
    assert sorted(k for k in before if after.get(k) != before[k]) == []
    assert _checkout_state() == checkout_before, "the installed runs changed the checkout"
