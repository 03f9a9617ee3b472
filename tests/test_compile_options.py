"""Per-file compiler options of the generated C: one list (codegen/exports.py COMPILE_OPTIONS), two builds.

The list reaches manifest.json at generation; the CMake harness and the Python loader both append a file's
options after their own flags (so they win). The sampled-loop maps are the list's current entries (-O1).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from heli_ptc.codegen import loader
from heli_ptc.codegen.exports import ANALYSIS_FILES, COMPILE_OPTIONS, EXPORTS
from heli_ptc.tools.harness import CMAKE_ARGS

from heli_ptc import ROOT

GENERATED = ROOT / "generated"


def test_the_manifest_carries_the_list_and_it_names_the_sampled_maps() -> None:
    """manifest.json's compile_options is COMPILE_OPTIONS; every file of a heli_sampled_* export is in it."""
    manifest = json.loads((GENERATED / "manifest.json").read_text())
    assert manifest["compile_options"] == {k: list(v) for k, v in COMPILE_OPTIONS.items()}
    sampled = {f"{e.file}.c" for e in EXPORTS if e.name.startswith("heli_sampled_")}
    assert sampled and sampled == {f"{s}.c" for s in ANALYSIS_FILES} == set(COMPILE_OPTIONS)
    for name in COMPILE_OPTIONS:
        assert (GENERATED / name).is_file(), name
    assert "heli_ctrl.c" not in COMPILE_OPTIONS and "heli_ros.c" not in COMPILE_OPTIONS  # the fast paths stay -O2


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_cmake_appends_each_files_options_after_the_builds_own(tmp_path: Path) -> None:
    """The configured compile commands: a listed file ends with its options (after -O2), no other file has them."""
    r = subprocess.run(["cmake", "-S", str(ROOT / "harness"), "-B", str(tmp_path), *CMAKE_ARGS["equiv"],
                        "-DCMAKE_EXPORT_COMPILE_COMMANDS=ON"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    seen = set()
    for c in json.loads((tmp_path / "compile_commands.json").read_text()):
        name = Path(c["file"]).name
        if Path(c["file"]).parent.resolve() != GENERATED.resolve():
            continue
        args = c["command"].split()
        if name in COMPILE_OPTIONS:
            seen.add(name)
            opts = list(COMPILE_OPTIONS[name])
            at = max(i for i in range(len(args)) if args[i:i + len(opts)] == opts)
            assert at > args.index("-O2"), (name, c["command"])
        else:
            assert "-O1" not in args, (name, c["command"])
    assert seen == set(COMPILE_OPTIONS)


def test_the_loader_appends_each_files_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """build_shared's compiler commands (recorded, nothing compiled): a listed file's options follow the flags."""
    gen = tmp_path / "gen"
    gen.mkdir()
    for name in ("heli_ctrl.c", *COMPILE_OPTIONS):
        (gen / name).write_text("int x;\n")
    (gen / "manifest.json").write_text((GENERATED / "manifest.json").read_text())
    monkeypatch.setattr(loader, "CACHE", tmp_path / "cache")
    seen: list[list[str]] = []

    def record(cmd: list[str]) -> subprocess.CompletedProcess[str]:
        if "-c" not in cmd:  # the link: stop here
            return subprocess.CompletedProcess(cmd, 1, "", "recorded, not compiled")
        seen.append(cmd)
        Path(cmd[-1]).write_bytes(b"")  # the object the compile would have written
        return subprocess.CompletedProcess(cmd, 0, "", "")

    monkeypatch.setattr(loader, "_compile", record)
    with pytest.raises(loader.BuildError, match="linking generated C failed"):
        loader.build_shared(gen)
    by_file = {Path(c[c.index("-c") + 1]).name: c for c in seen}
    assert set(by_file) == {"heli_ctrl.c", *COMPILE_OPTIONS}
    flags = [f for f in loader.EQUIVALENCE_FLAGS if f != "-shared"]
    for name, cmd in by_file.items():
        extra = list(COMPILE_OPTIONS.get(name, ()))
        assert cmd[1:1 + len(flags) + len(extra)] == flags + extra, (name, cmd)
