"""The Cortex-M4F build under QEMU: build, run, footprint, stack; BENCHMARKS.md lines.

``python -m heli_ptc.tools.bench_embedded`` prints the lines; :func:`benchmark_lines`
returns them (the hook for ``tools/bench.py``). The processor-in-the-loop test
(``tests/test_embedded_qemu.py``) uses the same functions:

* :func:`build` configures and builds ``harness/embedded`` for the target
  (``harness/cmake/arm-none-eabi-cortex-m4f.cmake``) or the host, at a precision;
* :func:`run_target` / :func:`run_host` run ``heli_pil`` (under
  ``qemu-system-arm -M mps2-an386`` with semihosting, or natively);
* :func:`write_law_points`, :func:`read_output`: the PIL file format
  (``harness/embedded/src/heli_pil.c``), its header checked against
  ``codegen/exports.py``;
* :func:`map_sections`: the input sections the linker kept (the map file);
* :func:`call_graph`, :func:`worst_stack`: a static stack analysis of the
  linked image (every function's frame from its prologue in the disassembly,
  maxima summed over the call graph); checked against ``-fstack-usage``;
* :func:`footprint`: .text/.data/.bss of the law and of the period.

Instruction counts: QEMU with ``-icount shift=0`` advances the virtual clock
by 1 ns per instruction; SysTick runs at the board's 25 MHz core clock, so one
tick is 40 instructions. :func:`insns_per_tick` measures that with a loop of
known length (``heli_pil calib``) instead of assuming it.
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from heli_ptc import ROOT

EMBEDDED = ROOT / "harness" / "embedded"
TOOLCHAIN = ROOT / "harness" / "cmake" / "arm-none-eabi-cortex-m4f.cmake"
PRECISIONS: tuple[str, ...] = ("float32", "float64")
KINDS: tuple[str, ...] = ("m4f", "host")
#: QEMU: the emulated board (Cortex-M4 with FPU) and deterministic instruction counting.
QEMU_MACHINE = "mps2-an386"
QEMU_ICOUNT = "shift=0,align=off,sleep=off"
PIL_MAGIC = 0x4C495048
#: Functions that must not be in a float32 image: libm's double functions and the soft-double helpers.
DOUBLE_SYMBOLS = re.compile(r"^(sin|cos|tan|tanh|sinh|cosh|exp|expm1|log|log1p|pow|sqrt|atan2?|asin|acos|fabs|floor"
                            r"|__ieee754_\w+(?<!f)|__kernel_(sin|cos|tan|rem_pio2)|__aeabi_d\w+|__aeabi_[fil]2d"
                            r"|__aeabi_d2\w+|__\w+df[23]|__extendsfdf2|__truncdfsf2)$")
#: Heap functions that must not be in any image.
HEAP_SYMBOLS = re.compile(r"^(_?malloc|_malloc_r|_?free|_free_r|_?calloc|_calloc_r|_?realloc|_realloc_r|_sbrk|_sbrk_r"
                          r"|__malloc_\w+)$")
#: The law's entry points and the period's, per precision.
LAW_ENTRIES = {"float32": ("heli_reference_f32_eval", "heli_ctrl_step_f32_eval"),
               "float64": ("heli_reference_eval", "heli_ctrl_step_eval")}
LOOP_ENTRIES = ("heli_period_f32_step",)


class EmbeddedError(RuntimeError):
    """A build or a run of the embedded program failed; the message has the tool's output."""


def tools_missing() -> list[str]:
    """The cross tools and emulator not installed (empty when all are).

    Returns
    -------
    list of str
        Missing programs among cmake, arm-none-eabi-gcc/objdump/nm/size, qemu-system-arm.
    """
    need = ("cmake", "arm-none-eabi-gcc", "arm-none-eabi-objdump", "arm-none-eabi-nm", "arm-none-eabi-size",
            "qemu-system-arm")
    return [t for t in need if shutil.which(t) is None]


def _run(cmd: Sequence[str], cwd: Path | None = None, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def build_dir(kind: str, precision: str) -> Path:
    """The binary directory of a build: ``embedded-<kind>-<precision>`` under :func:`heli_ptc.build_dir`."""
    from heli_ptc import build_dir as builds

    return builds(f"embedded-{kind}-{precision}")


def build(kind: str, precision: str = "float32", targets: Sequence[str] = ()) -> Path:
    """Configure (when needed) and build ``harness/embedded``.

    Parameters
    ----------
    kind : str
        ``"m4f"`` (the Cortex-M4F image: ``heli_pil.elf``, ``heli_pil_trace.elf``
        and their ``.map``) or ``"host"`` (``heli_pil``, ``heli_pil_replay``).
    precision : str
        ``"float32"`` (``generated/*_f32.c`` and ``harness/period_f32``) or ``"float64"``.
    targets : sequence of str
        CMake targets (default: all).

    Returns
    -------
    Path
        The binary directory.

    Raises
    ------
    ValueError
        If kind or precision is not one of :data:`KINDS` / :data:`PRECISIONS`.
    EmbeddedError
        If configuring or building fails (CMake's output in the message).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    bdir = build_dir(kind, precision)
    args = ["cmake", "-S", EMBEDDED, "-B", bdir, f"-DHELI_PRECISION={precision}"]
    if kind == "m4f":
        args.append(f"-DCMAKE_TOOLCHAIN_FILE={TOOLCHAIN}")
    for cmd in (args, ["cmake", "--build", bdir, "-j", str(os.cpu_count() or 1),
                       *(a for t in targets for a in ("--target", t))]):
        r = _run(cmd)
        if r.returncode != 0:
            raise EmbeddedError(f"{' '.join(map(str, cmd))} failed:\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}")
    return bdir


def run_target(elf: Path, args: Sequence[str], cwd: Path, timeout: float = 300.0) -> str:
    """Run ``elf`` under QEMU (mps2-an386, semihosting, ``-icount``) in ``cwd``; its console output.

    QEMU writes the semihosting console (SYS_WRITE0) to its standard error;
    the returned text is standard output then standard error.

    Raises
    ------
    EmbeddedError
        If the program exits nonzero or QEMU fails.
    """
    cfg = ",".join(["enable=on", "target=native", *(f"arg={a}" for a in ("heli_pil", *args))])
    cmd = ["qemu-system-arm", "-M", QEMU_MACHINE, "-nographic", "-monitor", "none", "-serial", "none",
           "-icount", QEMU_ICOUNT, "-semihosting-config", cfg, "-kernel", str(elf)]
    r = _run(cmd, cwd=cwd, timeout=timeout)
    if r.returncode != 0:
        raise EmbeddedError(f"{' '.join(cmd)}: exit {r.returncode}\n{r.stdout}\n{r.stderr}")
    return r.stdout + r.stderr


def run_host(exe: Path, args: Sequence[str], cwd: Path, timeout: float = 300.0) -> str:
    """Run the host build of the PIL program in ``cwd``; its standard output.

    Raises
    ------
    EmbeddedError
        If the program exits nonzero.
    """
    r = _run([exe, *args], cwd=cwd, timeout=timeout)
    if r.returncode != 0:
        raise EmbeddedError(f"{exe} {' '.join(args)}: exit {r.returncode}\n{r.stdout}\n{r.stderr}")
    return r.stdout


def console_values(text: str, head: str) -> dict[str, str]:
    """The ``key=value`` pairs of the console lines starting with ``head`` (all of them, merged).

    Raises
    ------
    EmbeddedError
        If no line starts with ``head``.
    """
    found: dict[str, str] | None = None
    for line in text.splitlines():
        if line.startswith(head + " "):
            found = {**(found or {}), **dict(kv.split("=", 1) for kv in line.split()[1:])}
    if found is None:
        raise EmbeddedError(f"no '{head} ...' line in the program's output:\n{text}")
    return found


# ---- the PIL file format ---------------------------------------------------------------------------------------

def _dtype(precision: str) -> np.dtype:
    return np.dtype("<f4" if precision == "float32" else "<f8")


#: A record's layout: its fields (as the program's header declares them), each a run of ports (name, size).
_Layout = tuple[tuple[str, tuple[tuple[str, int], ...]], ...]
#: The exports the law evaluates, in order: the reference, then the control law.
LAW_EXPORTS: tuple[str, ...] = ("heli_reference", "heli_ctrl_step")


def law_layout() -> tuple[_Layout, _Layout]:
    """The law's records from ``codegen/exports.py``: each field a generated struct, its ports in order.

    Returns
    -------
    (_Layout, _Layout)
        Input: heli_reference's inputs, heli_ctrl_step's inputs; output:
        ``status``, heli_reference's outputs, heli_ctrl_step's outputs.
    """
    from heli_ptc.codegen.exports import by_name

    exps = [by_name(n) for n in LAW_EXPORTS]
    fin = tuple((e.name, tuple((p.name, p.size) for p in e.inputs)) for e in exps)
    fout = (("status", (("status", 1),)), *((e.name, tuple((p.name, p.size) for p in e.outputs)) for e in exps))
    return fin, fout


def _fed_by_the_program() -> set[str]:
    """Inputs of the later exports that an earlier export's output fills on the target (heli_ctrl_step's r)."""
    from heli_ptc.codegen.exports import by_name

    exps = [by_name(n) for n in LAW_EXPORTS]
    outs = {p.name for e in exps[:-1] for p in e.outputs}
    return {p.name for e in exps[1:] for p in e.inputs if p.name in outs}


def law_points(t: np.ndarray, x: np.ndarray, refp: np.ndarray, pc: np.ndarray, pp: np.ndarray) -> dict[str, np.ndarray]:
    """Law input points from closed-loop states: z and est taken from X by slot name.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times.
    x : ndarray, shape (n, NX)
        Closed-loop states X (models/signals.py X: z, then the estimates).
    refp, pc, pp : ndarray
        The scenario's parameter vectors, shapes (NREFP,), (NPC,), (NPP,), repeated for every point.

    Returns
    -------
    dict of str to ndarray
        One (n, size) array per input port of :func:`law_layout`.
    """
    from heli_ptc.models import signals

    x = np.atleast_2d(x)
    n = x.shape[0]
    zi = [signals.X.index(name) for name in signals.Z.names]
    ei = [signals.X.index(name) for name in signals.EST.names]
    return {"t": np.asarray(t, dtype=float).reshape(n), "z": x[:, zi], "est": x[:, ei],
            "refp": np.tile(refp, (n, 1)), "pc": np.tile(pc, (n, 1)), "pp": np.tile(pp, (n, 1))}


def write_law_points(path: Path, points: dict[str, np.ndarray], precision: str) -> int:
    """Write law input records (:func:`law_layout`) in the build's real type.

    Parameters
    ----------
    path : Path
        The file to write.
    points : dict of str to ndarray
        One (n, size) array per input port by name (``t`` may be (n,); a port
        of both exports, such as t, takes the same values in both); the ports
        the program fills itself (heli_ctrl_step's r) are written as 0.
    precision : str
        ``"float32"`` or ``"float64"``.

    Returns
    -------
    int
        The number of records n.

    Raises
    ------
    ValueError
        If a port is missing or has the wrong shape (the message names it).
    """
    fin, _ = law_layout()
    fed = _fed_by_the_program()
    n = len(np.atleast_1d(points["t"])) if "t" in points else None
    cols = []
    for _, ports in fin:
        for name, size in ports:
            if name in fed:
                cols.append(np.zeros((n or 0, size)))
                continue
            if name not in points:
                raise ValueError(f"points: no port {name!r} (need {sorted({p for _, ps in fin for p, _ in ps} - fed)})")
            a = np.asarray(points[name], dtype=float).reshape(len(points[name]), -1)
            if a.shape[1] != size or (n is not None and a.shape[0] != n):
                raise ValueError(f"points[{name!r}]: shape {a.shape}, need ({n or 'n'}, {size})")
            n = a.shape[0]
            cols.append(a)
    np.column_stack(cols).astype(_dtype(precision)).tofile(path)
    return int(n or 0)


def read_output(path: Path, precision: str, want_in: _Layout, want_out: _Layout) -> dict[str, np.ndarray]:
    """Read a PIL output file, checking its header against the expected layout.

    Parameters
    ----------
    path : Path
        Output of ``heli_pil law`` or ``heli_pil loop``.
    precision : str
        ``"float32"`` or ``"float64"``.
    want_in, want_out : _Layout
        The layout the program must have declared (its input, its output).

    Returns
    -------
    dict of str to ndarray
        One (n, size) array per output port, in the file's real type.

    Raises
    ------
    EmbeddedError
        If the header does not match (names the difference).
    """
    raw = Path(path).read_bytes()
    hdr = np.frombuffer(raw[:12], dtype="<i4")
    if hdr.size < 3 or hdr[0] != PIL_MAGIC:
        raise EmbeddedError(f"{path}: not a heli_pil output (magic {hdr[:1]})")
    dt = _dtype(precision)
    if hdr[1] != dt.itemsize:
        raise EmbeddedError(f"{path}: real of {hdr[1]} bytes, expected {dt.itemsize} ({precision})")
    nin = int(hdr[2])
    h = np.frombuffer(raw[:4 * (3 + nin + 1)], dtype="<i4")
    nout = int(h[3 + nin])
    full = np.frombuffer(raw[:4 * (4 + nin + nout)], dtype="<i4")
    got_in, got_out = [int(x) for x in full[3:3 + nin]], [int(x) for x in full[4 + nin:]]
    sizes_in = [sum(s for _, s in ports) for _, ports in want_in]
    sizes_out = [sum(s for _, s in ports) for _, ports in want_out]
    if got_in != sizes_in or got_out != sizes_out:
        raise EmbeddedError(f"{path}: the program's records are {got_in} -> {got_out} reals, codegen/exports.py "
                            f"says {sizes_in} -> {sizes_out} ({[f for f, _ in want_in]} -> "
                            f"{[f for f, _ in want_out]}); rebuild harness/embedded")
    body = np.frombuffer(raw[4 * (4 + nin + nout):], dtype=dt)
    width = sum(sizes_out)
    if body.size % width:
        raise EmbeddedError(f"{path}: {body.size} values, not a multiple of the record width {width}")
    rec = body.reshape(-1, width)
    out: dict[str, np.ndarray] = {}
    k = 0
    for _, ports in want_out:
        for name, size in ports:
            if name in out:
                raise EmbeddedError(f"port {name!r} is in two fields of the output: name them apart")
            out[name] = rec[:, k:k + size]
            k += size
    return out


def loop_layout(config_words: int) -> tuple[_Layout, _Layout]:
    """The period's configuration field and its output record fields, one port each.

    Parameters
    ----------
    config_words : int
        Size of ``heli_period_f32_config`` in 4-byte words (the size of the file
        :func:`period_config` wrote, over 4): the configuration's layout is the C's alone.

    Returns
    -------
    tuple
        Configuration (one field: the struct); output ``status, v, z, est`` after each
        heli_period_f32_step.
    """
    from heli_ptc.models import signals

    out = (("status", 1), ("v", signals.V.size), ("z", signals.Z.size), ("est", signals.EST.size))
    return (("config", (("config", config_words),)),), tuple((n, ((n, s),)) for n, s in out)


def period_config(scenario_path: Path, cfg_path: Path) -> int:
    """Write a scenario's float32 period configuration with ``heli_f32_sim --dump-config``.

    The C's ``heli_f32_config_from_scenario`` makes it (the struct's bytes; ``heli_pil loop`` reads them).

    Parameters
    ----------
    scenario_path : Path
        The scenario.
    cfg_path : Path
        File to write.

    Returns
    -------
    int
        The configuration's size in 4-byte words.

    Raises
    ------
    EmbeddedError
        If heli_f32_sim refuses the scenario (its message).
    """
    from heli_ptc.tools import harness

    exe = harness.build("equiv", targets=("heli_f32_sim",)) / "heli_f32_sim"
    r = _run([str(exe), "--dump-config", str(cfg_path), str(scenario_path)])
    if r.returncode != 0:
        raise EmbeddedError(f"heli_f32_sim --dump-config {scenario_path}: {r.stderr.strip()}")
    size = cfg_path.stat().st_size
    if size % 4:
        raise EmbeddedError(f"{cfg_path}: {size} bytes, not a whole number of 4-byte words")
    return size // 4


def write_loop_sequence(seq_path: Path, k: np.ndarray, counts: np.ndarray) -> None:
    """Write the period's sequence of readings (int32 k, pitch, yaw counts per record).

    Parameters
    ----------
    seq_path : Path
        File to write.
    k : ndarray, shape (n,)
        Period indices.
    counts : ndarray, shape (n, 2)
        Encoder counts [pitch, yaw].

    Raises
    ------
    ValueError
        If ``counts`` is not (n, 2).
    """
    counts = np.asarray(counts)
    if counts.shape != (len(k), 2):
        raise ValueError(f"counts: shape {counts.shape}, need ({len(k)}, 2)")
    np.column_stack([np.asarray(k), counts]).astype("<i4").tofile(seq_path)


def ulp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in units in the last place between same-typed floats (0 for equal bits, +-0 equal).

    Parameters
    ----------
    a, b : ndarray
        float32 or float64 arrays of one shape.

    Returns
    -------
    ndarray of int64
        The number of representable values between a and b (NaN against
        anything else: the largest int64).
    """
    a, b = np.asarray(a), np.asarray(b)
    it = {4: np.int32, 8: np.int64}[a.dtype.itemsize]

    def ordered(x: np.ndarray) -> np.ndarray:
        i = x.view(it).astype(np.int64)
        return np.where(i < 0, np.int64(np.iinfo(it).min) - i, i)

    d = np.abs(ordered(a) - ordered(b))
    both_nan = np.isnan(a) & np.isnan(b)
    one_nan = np.isnan(a) ^ np.isnan(b)
    return np.where(both_nan, 0, np.where(one_nan, np.iinfo(np.int64).max, d))


# ---- the map file and the disassembly ------------------------------------------------------------------------

@dataclass(frozen=True)
class Section:
    """An input section the linker kept.

    Parameters
    ----------
    out : str
        Output section (``.text``, ``.data``, ``.bss``, ...).
    name : str
        Input section name (``.text.heli_ctrl_step_f32``, ``.rodata``...).
    size : int
        Bytes.
    obj : str
        The object file (``libm.a(lib_a-sf_sin.o)``).
    symbols : tuple of str
        Global symbols the map lists in it.
    """

    out: str
    name: str
    size: int
    obj: str
    symbols: tuple[str, ...]


def map_sections(map_path: Path) -> list[Section]:
    """The kept input sections of a GNU ld map file (``-Wl,-Map``).

    Parameters
    ----------
    map_path : Path
        The map file.

    Returns
    -------
    list of Section
        Every input section with a nonzero size in the memory map.
    """
    text = Path(map_path).read_text()
    body = text[text.index("Linker script and memory map"):]
    out: list[Section] = []
    cur_out = ""
    pending: str | None = None
    cur: dict | None = None
    for line in body.splitlines():
        m_out = re.match(r"^(\.[\w.]+)\s+0x[0-9a-f]+\s+0x[0-9a-f]+", line)
        if m_out or re.match(r"^(\.[\w.]+)\s*$", line) or line.startswith("/DISCARD/"):
            cur_out = (m_out.group(1) if m_out else line.split()[0]) if not line.startswith("/DISCARD/") else ""
            pending = None
            continue
        m = re.match(r"^ (\.[\w.$]+|COMMON)(?:\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S.*))?$", line)
        if m:
            if cur is not None and cur["size"]:
                out.append(Section(**{**cur, "symbols": tuple(cur["symbols"])}))
            cur = None
            if m.group(2) is None:
                pending = m.group(1)
                continue
            cur = {"out": cur_out, "name": m.group(1), "size": int(m.group(3), 16), "obj": m.group(4).strip(),
                   "symbols": []}
            pending = None
            continue
        m2 = re.match(r"^\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S.*)$", line)
        if pending is not None and m2:
            if cur is not None and cur["size"]:
                out.append(Section(**{**cur, "symbols": tuple(cur["symbols"])}))
            cur = {"out": cur_out, "name": pending, "size": int(m2.group(2), 16), "obj": m2.group(3).strip(),
                   "symbols": []}
            pending = None
            continue
        m3 = re.match(r"^\s+0x([0-9a-f]+)\s+([A-Za-z_][\w.$]*)\s*$", line)
        if m3 and cur is not None:
            cur["symbols"].append(m3.group(2))
    if cur is not None and cur["size"] and cur_out:
        out.append(Section(**{**cur, "symbols": tuple(cur["symbols"])}))
    return [s for s in out if s.out]


_REGS = re.compile(r"\{([^}]*)\}")


def _reg_count(spec: str) -> tuple[int, int]:
    """(core registers, bytes of FP registers) in a register list ``r4-r7, lr`` / ``d8-d9`` / ``s16``."""
    n, fp = 0, 0
    for part in spec.replace(" ", "").split(","):
        if not part:
            continue
        m = re.match(r"^([rsd])(\d+)-[rsd](\d+)$", part)
        kind, count = (m.group(1), int(m.group(3)) - int(m.group(2)) + 1) if m else (part[0], 1)
        if re.match(r"^(sl|fp|ip|sp|lr|pc|r\d+)$", part):
            kind = "r"  # sl, fp, ip: r10-r12
        if kind == "d":
            fp += 8 * count
        elif kind == "s":
            fp += 4 * count
        else:
            n += count
    return n, fp


@dataclass
class Function:
    """A function of the linked image (static stack analysis).

    Parameters
    ----------
    name : str
        Symbol.
    frame : int
        Bytes its prologue(s) take from the stack (push, vpush, sub sp, str ... [sp, #-n]!).
    calls : set of str
        Direct callees (bl, and tail branches to another function's start).
    indirect : bool
        It makes an indirect call (blx rN): the analysis cannot bound it.
    """

    name: str
    frame: int
    calls: set[str]
    indirect: bool


def call_graph(elf: Path) -> dict[str, Function]:
    """Every function of ``elf`` with its stack frame and callees, from ``arm-none-eabi-objdump -d``.

    Parameters
    ----------
    elf : Path
        The linked image.

    Returns
    -------
    dict of str to Function
    """
    dis = _run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", elf]).stdout
    funcs: dict[str, Function] = {}
    cur: Function | None = None
    for line in dis.splitlines():
        m = re.match(r"^[0-9a-f]+ <([^>]+)>:$", line)
        if m:
            cur = funcs.setdefault(m.group(1), Function(m.group(1), 0, set(), False))
            continue
        m = re.match(r"^\s+[0-9a-f]+:\s+(\S+)\s*(.*)$", line)
        if not m or cur is None:
            continue
        op, arg = m.group(1), m.group(2)
        base = op.split(".")[0]
        if base in ("push", "stmdb") and (base == "push" or arg.startswith("sp!")):
            core, fp = _reg_count(_REGS.search(arg).group(1))
            cur.frame += 4 * core + fp
        elif base == "vpush":
            cur.frame += _reg_count(_REGS.search(arg).group(1))[1]
        elif base in ("sub", "subw") and re.match(r"^sp,\s*(sp,\s*)?#\d+", arg):
            cur.frame += int(arg.split("#")[1].split()[0])
        elif base in ("str", "strd") and re.search(r"\[sp,\s*#-(\d+)\]!", arg):
            cur.frame += int(re.search(r"\[sp,\s*#-(\d+)\]!", arg).group(1))
        elif base == "bl":
            t = re.search(r"<([^>+]+)>", arg)
            if t:
                cur.calls.add(t.group(1))
        elif base == "blx":
            cur.indirect = True
        elif base == "b" or op.startswith("b."):
            t = re.search(r"<([^>+]+)>", arg)
            if t and t.group(1) != cur.name:
                cur.calls.add(t.group(1))  # a tail call: counted on top of this frame (an upper bound)
    return funcs


def worst_stack(graph: dict[str, Function], root: str) -> tuple[int, list[str]]:
    """The deepest stack below ``root``'s caller and the call path that reaches it.

    Parameters
    ----------
    graph : dict of str to Function
        From :func:`call_graph`.
    root : str
        The entry function.

    Returns
    -------
    (int, list of str)
        Bytes, and the path root -> ... -> deepest function.

    Raises
    ------
    EmbeddedError
        On recursion, an indirect call or an unknown function on the way (no bound).
    """
    memo: dict[str, tuple[int, list[str]]] = {}

    def go(f: str, stack: tuple[str, ...]) -> tuple[int, list[str]]:
        if f in stack:
            raise EmbeddedError(f"recursion {' -> '.join((*stack, f))}: no static stack bound")
        if f not in graph:
            raise EmbeddedError(f"{f} (called from {stack[-1] if stack else '?'}) is not in the image")
        if f in memo:
            return memo[f]
        fn = graph[f]
        if fn.indirect:
            raise EmbeddedError(f"{f} makes an indirect call: no static stack bound")
        best = (0, [])
        for c in sorted(fn.calls):
            d = go(c, (*stack, f))
            if d[0] > best[0]:
                best = d
        memo[f] = (fn.frame + best[0], [f, *best[1]])
        return memo[f]

    return go(root, ())


def reachable(graph: dict[str, Function], roots: Iterable[str]) -> set[str]:
    """The functions reachable from ``roots`` through direct calls."""
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        f = todo.pop()
        if f in seen or f not in graph:
            continue
        seen.add(f)
        todo.extend(graph[f].calls)
    return seen


#: The CMake targets whose objects are linked into heli_pil.elf (not the libm-hooked variant's).
PIL_TARGETS: tuple[str, ...] = ("heli_pil", "heli_law", "heli_target_rt")


def stack_usage_files(bdir: Path, targets: Sequence[str] = PIL_TARGETS) -> dict[str, int]:
    """Function -> bytes from the ``-fstack-usage`` files (``.su``) of the objects of ``targets``.

    Parameters
    ----------
    bdir : Path
        A target build directory.
    targets : sequence of str
        CMake targets (their objects live in ``CMakeFiles/<target>.dir``).

    Returns
    -------
    dict of str to int
        Function name -> its frame in bytes (the largest if a name is listed twice).
    """
    su: dict[str, int] = {}
    for p in (q for t in targets for q in (Path(bdir) / "CMakeFiles" / f"{t}.dir").rglob("*.su")):
        for line in p.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) >= 2:
                name = parts[0].rsplit(":", 1)[-1]
                su[name] = max(su.get(name, 0), int(parts[1]))
    return su


# ---- footprint --------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Footprint:
    """Bytes of a part of the image by output section class.

    Parameters
    ----------
    text : int
        Code and read-only data in flash (.text, .rodata, .ARM.exidx).
    data : int
        Initialised RAM (.data; also occupies flash for its initial values).
    bss : int
        Zeroed RAM (.bss), the PIL's static buffers included where they are the part's.
    code_own : int
        The part's own code in ``text``: its objects' sections without the runtime libraries.
    """

    text: int
    data: int
    bss: int
    code_own: int


_RUNTIME = re.compile(r"lib(m|c|gcc|c_nano)\.a\(")


#: The image's allocated output sections (target/mps2_an386.ld) by class; others (.debug_*, .comment) are not loaded.
_CLASS = {".isr_vector": "text", ".text": "text", ".ARM.exidx": "text", ".data": "data", ".bss": "bss"}


def _klass(out: str) -> str | None:
    return _CLASS.get(out)


def part_footprint(sections: Sequence[Section], graph: dict[str, Function], roots: Sequence[str]) -> Footprint:
    """The footprint of what ``roots`` need: the sections of every function reachable from them.

    A section belongs to the part when its name is ``.text.<f>`` / ``.rodata.<f>``
    for a reachable f, or it defines a reachable global symbol; for a library
    member (libm, libc, libgcc: one function per object, no function sections)
    every kept section of that member then counts (its constant tables).

    Parameters
    ----------
    sections : sequence of Section
        From :func:`map_sections`.
    graph : dict of str to Function
        From :func:`call_graph`.
    roots : sequence of str
        Entry functions.

    Returns
    -------
    Footprint
    """
    fns = reachable(graph, roots)
    sizes = {"text": 0, "data": 0, "bss": 0}
    own = 0
    members = {s.obj for s in sections if _RUNTIME.search(s.obj) and (set(s.symbols) & fns)}
    for s in sections:
        suffix = s.name.split(".", 2)[-1] if s.name.count(".") >= 2 else ""
        mine = suffix in fns or bool(set(s.symbols) & fns) or s.obj in members
        if not mine or _klass(s.out) is None:
            continue
        sizes[_klass(s.out)] += s.size
        if _klass(s.out) == "text" and not _RUNTIME.search(s.obj):
            own += s.size
    return Footprint(sizes["text"], sizes["data"], sizes["bss"], own)


def image_footprint(sections: Sequence[Section]) -> Footprint:
    """The whole image (the stack reservation not counted)."""
    sizes = {"text": 0, "data": 0, "bss": 0}
    own = 0
    for s in sections:
        if _klass(s.out) is None:
            continue
        sizes[_klass(s.out)] += s.size
        if _klass(s.out) == "text" and not _RUNTIME.search(s.obj):
            own += s.size
    return Footprint(sizes["text"], sizes["data"], sizes["bss"], own)


def insns_per_tick(elf: Path, cwd: Path, n: int = 1_000_000) -> float:
    """Instructions per SysTick tick under ``-icount``, from a loop of 2 n instructions (``heli_pil calib``)."""
    v = console_values(run_target(elf, ["calib", str(n)], cwd), "calib")
    return 2.0 * n / int(v["ticks"])


def law_instructions(elf: Path, points_file: Path, cwd: Path, n: int = 2000) -> float:
    """Instructions per law step (reference + law) under QEMU: (ticks of n steps - ticks of 0) / n."""
    v = console_values(run_target(elf, ["bench", points_file.name, str(n)], cwd), "bench")
    return (int(v["ticks_n"]) - int(v["ticks_0"])) / n * insns_per_tick(elf, cwd)


def host_law_ns(exe: Path, points_file: Path, cwd: Path, n: int = 20000, reps: int = 11) -> float:
    """Nanoseconds per law step of the host build: median over ``reps`` runs of n steps."""
    per = []
    for _ in range(reps):
        v = console_values(run_host(exe, ["bench", points_file.name, str(n)], cwd), "bench")
        per.append((int(v["ticks_n"]) - int(v["ticks_0"])) / n)
    return statistics.median(per)


def host_text(exe: Path, names: Iterable[str]) -> int:
    """Bytes of code of the named functions in a host executable (``nm -S`` sizes; absent names count 0).

    Parameters
    ----------
    exe : Path
        The host build.
    names : iterable of str
        Function names (e.g. the law's own functions on the target).

    Returns
    -------
    int
    """
    want = set(names)
    total = 0
    for line in _run(["nm", "-S", exe]).stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tT" and parts[3] in want:
            total += int(parts[1], 16)
    return total


def without_large_argument_reduction(graph: dict[str, Function]) -> dict[str, Function]:
    """The call graph without newlib's Payne-Hanek reduction (``__kernel_rem_pio2f`` / ``__kernel_rem_pio2``).

    newlib's sin/cos call it only for ``|x| > 2^7 pi/2`` (about 201 rad); the
    law's angles never get there, the reference's 2 pi f t does for t > 201 / (2 pi f). The float32 law
    does not call them (codegen/trig_f32.py); the float64 law does.
    """
    big = {"__kernel_rem_pio2f", "__kernel_rem_pio2"}
    return {k: Function(v.name, v.frame, v.calls - big, v.indirect) for k, v in graph.items()}


def footprint_report(precision: str = "float32") -> dict[str, object]:
    """Build the target image and measure: footprints, stacks (static and painted), instructions per law step.

    Parameters
    ----------
    precision : str
        ``"float32"`` or ``"float64"``.

    Returns
    -------
    dict
        ``law``, ``loop``, ``image`` (Footprint), ``law_stack``, ``loop_stack``
        (bytes, static), ``law_stack_path``, ``law_stack_painted`` (bytes),
        ``law_insns`` (per step), ``host_law_ns``, ``host_law_text``, ``double_symbols``.
    """
    import tempfile

    bdir = build("m4f", precision)
    hdir = build("host", precision)
    elf = bdir / "heli_pil.elf"
    sections = map_sections(bdir / "heli_pil.map")
    graph = call_graph(elf)
    entries = LAW_ENTRIES[precision]
    law_stack = max((worst_stack(graph, e) for e in entries), key=lambda x: x[0])
    small = without_large_argument_reduction(graph)
    own = {f for f in reachable(graph, entries) if f.startswith("heli_")}
    res: dict[str, object] = {
        "precision": precision,
        "law": part_footprint(sections, graph, entries),
        "image": image_footprint(sections),
        "law_stack": law_stack[0],
        "law_stack_path": law_stack[1],
        "law_stack_small_args": max(worst_stack(small, e)[0] for e in entries),
        "double_symbols": sorted(f for f in graph if DOUBLE_SYMBOLS.match(f)),
    }
    if precision == "float32":
        res["loop"] = part_footprint(sections, graph, LOOP_ENTRIES)
        res["loop_stack"] = worst_stack(graph, LOOP_ENTRIES[0])[0]
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        from heli_ptc.models import scenario

        v = scenario.load_vectors(ROOT / "scenarios" / "paper.json")
        pts = law_points(np.array([1.0]), v.x0, v.refp, v.pc, v.pp)
        write_law_points(t / "pt.bin", pts, precision)
        res["law_insns"] = law_instructions(elf, t / "pt.bin", t)
        out = run_target(elf, ["law", "pt.bin", "o.bin"], t)
        res["law_stack_painted"] = int(console_values(out, "law")["stack_bytes"])
        res["host_law_ns"] = host_law_ns(hdir / "heli_pil", t / "pt.bin", t)
        res["host_law_text"] = host_text(hdir / "heli_pil", own)
    return res


#: Goals of issue 16 for the target build.
GOAL_LAW_TEXT = 8 * 1024
GOAL_STACK = 512


def benchmark_lines() -> list[str]:
    """The BENCHMARKS.md section of the Cortex-M4F build (target figures next to the host's).

    Returns
    -------
    list of str
        Markdown lines (a heading, a table, the method), or a line saying why
        nothing was measured (the cross tools or QEMU missing).
    """
    miss = tools_missing()
    if miss:
        return ["## Cortex-M4F (QEMU mps2-an386)", "", f"Not measured: {', '.join(miss)} not installed "
                "(tools/bootstrap.sh installs them).", ""]
    rows = []
    for prec in PRECISIONS:
        r = footprint_report(prec)
        law, img = r["law"], r["image"]
        assert isinstance(law, Footprint) and isinstance(img, Footprint)
        def verdict(value: int, goal: int) -> str:
            return "met" if value <= goal else f"missed by {value - goal} B"

        rows.append(f"| {prec} law (reference + ctrl_step): own code | {law.code_own} B | {r['host_law_text']} B "
                    f"(x86-64 -O2, the same functions) | <= 8 KiB: {verdict(law.code_own, GOAL_LAW_TEXT)} |")
        rows.append(f"| {prec} law with the newlib libm / libgcc it pulls in | {law.text} B / {law.data} B / "
                    f"{law.bss} B | | <= 8 KiB: {verdict(law.text, GOAL_LAW_TEXT)} |")
        path = " > ".join(r["law_stack_path"])
        rows.append(f"| {prec} law worst-case stack | {r['law_stack']} B static (path {path}); "
                    f"{r['law_stack_painted']} B painted | | <= 512 B: {verdict(r['law_stack'], GOAL_STACK)} |")
        if r["law_stack_small_args"] != r["law_stack"]:  # libm's Payne-Hanek path is in the graph (float64)
            rows.append(f"| {prec} law stack, sin/cos arguments within 201 rad | {r['law_stack_small_args']} B "
                        f"static | | <= 512 B: {verdict(r['law_stack_small_args'], GOAL_STACK)} |")
        rows.append(f"| {prec} law step | {r['law_insns']:.0f} instructions (QEMU -icount) | "
                    f"{r['host_law_ns']:.0f} ns (host build of the same C, median of 11) | |")
        if "loop" in r:
            loop = r["loop"]
            assert isinstance(loop, Footprint)
            rows.append(f"| {prec} period (heli_period_f32_step, the law included) | {loop.text} B / {loop.data} B / "
                        f"{loop.bss} B ({loop.code_own} B own code); stack {r['loop_stack']} B static | | |")
        rows.append(f"| {prec} whole PIL image | {img.text} B / {img.data} B / {img.bss} B | | |")
        if prec == "float32":
            rows.append(f"| float32 image: double libm / soft-double symbols | "
                        f"{', '.join(r['double_symbols']) or 'none'} | | none |")
    return ["## Cortex-M4F (QEMU mps2-an386)", "",
            "`python -m heli_ptc.tools.bench_embedded`. Sizes .text / .data / .bss from the link map "
            "(every section of the functions reachable from the entry points; library members whole). "
            "Stack: static, each function's frame from its prologue in the disassembly, maxima summed over the "
            "call graph (checked against -fstack-usage by tests/test_embedded_qemu.py), and painted (the deepest "
            "word written over all PIL points). Instructions: QEMU -icount shift=0, SysTick ticks of N steps "
            "minus 0 steps, times instructions per tick measured with a loop of known length; instructions, "
            "not Cortex-M4 cycles.", "",
            "| what | target (Cortex-M4F, -O2) | host | goal |", "|---|---|---|---|", *rows, ""]


def main(argv: Sequence[str] | None = None) -> int:
    """Print :func:`benchmark_lines`."""
    print("\n".join(benchmark_lines()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
