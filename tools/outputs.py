"""Trajectory files: Parquet (default) or CSV, their size estimate and guard, and streaming from heli_sim.

A trajectory is a table whose first columns are :data:`models.signals.CSV_COLUMNS`
(SI units), optionally followed by extra columns (the rig-realistic extras of
``heli_sim --mode rig``, ``row_kind`` of a rig log). Parquet files carry, as
key-value metadata:

* ``heli.units``: JSON object, column -> SI unit, derived from the layouts of
  :mod:`models.signals` (:func:`column_units`; ``""`` for extra columns);
* ``heli.scenario_sha256``: SHA-256 of the effective scenario JSON (overrides applied);
* ``heli.manifest_input_hash``: ``input_hash`` of ``generated/manifest.json``
  (which models/ and code generator produced the C);
* ``heli.source``, ``heli.decimate``, ``heli.dt``: what produced the rows, every
  how many steps (or samples) a row was kept, the step (s).

The size guard (:func:`estimate`, :func:`guard`) runs before any run: rows times
bytes per row of the chosen format, from ``t_end``, the step and the decimation.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from heli_ptc.models import signals

from heli_ptc import ROOT

#: Trajectory file formats (the first is the default).
FORMATS: tuple[str, ...] = ("parquet", "csv")
#: Suffix of each format.
SUFFIX: dict[str, str] = {"parquet": ".parquet", "csv": ".csv"}
#: Rows the report's figures draw at most; the default decimation aims at this many rows.
FIGURE_ROWS = 6000
#: Worst-case bytes of one value per format: CSV ``%.17g`` (sign, 17 digits, point, ``e-308``) plus the
#: separator; Parquet float64 before compression (compression only shrinks it).
BYTES_PER_VALUE: dict[str, int] = {"csv": 25, "parquet": 8}
#: Fixed overhead of one file (Parquet footer and metadata, CSV header), bytes.
FILE_OVERHEAD_BYTES = 64 * 1024
#: Default bound of the size guard (MB = 1e6 bytes): ``--max-output-mb``.
DEFAULT_MAX_OUTPUT_MB = 500.0
#: Parquet compression codec.
COMPRESSION = "zstd"
#: Bytes per block read when streaming (heli_sim's CSV over a pipe): one record batch each.
BLOCK_BYTES = 1 << 20
#: Rows per Parquet row group when streaming.
ROW_GROUP_ROWS = 1 << 16


class OutputTooLarge(ValueError):
    """A run would write more than the size guard allows (exit code 2)."""


class TrajectoryError(ValueError):
    """A trajectory file is missing or malformed; the message names the file."""


def column_units(columns: Iterable[str] = signals.CSV_COLUMNS) -> dict[str, str]:
    """The SI unit of each trajectory column, from the layouts of :mod:`models.signals`.

    Parameters
    ----------
    columns : iterable of str
        Column names; those beyond :data:`models.signals.CSV_COLUMNS` get ``""``.

    Returns
    -------
    dict of str to str
        Unit by column (``"1"`` dimensionless, as in models/signals.py).
    """
    known: dict[str, str] = {}
    for col, src, slot in signals.CSV:
        vec = signals.CSV_SOURCES[src]
        known[col] = "s" if vec is None else vec.entries[vec.index(slot)].unit
    return {c: known.get(c, "") for c in columns}


def manifest_hash() -> str:
    """``input_hash`` of ``generated/manifest.json`` (``""`` when absent).

    Returns
    -------
    str
        The hash.
    """
    p = ROOT / "generated" / "manifest.json"
    try:
        return str(json.loads(p.read_text(encoding="utf-8")).get("input_hash", ""))
    except (OSError, ValueError):
        return ""


def sha256_of(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes.

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    str
        Hex digest.
    """
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def figure_decimate(n_steps: int, floor: int = 1, rows: int = FIGURE_ROWS) -> int:
    """The decimation the report's figures need: a 1-2-5 multiple of ``floor`` giving at least ``rows`` rows.

    Parameters
    ----------
    n_steps : int
        Steps (or samples) of the run.
    floor : int
        The finest decimation allowed (the scenario's ``sim.decimate``); the result is a multiple of it,
        so the rows stay on the scenario's own output grid.
    rows : int
        Rows wanted at least (when the run has them).

    Returns
    -------
    int
        ``floor * f`` with ``f`` the largest of 1, 2, 5, 10, 20, 50, ... with ``n_steps / (floor * f) >= rows``
        (``floor`` when even that gives fewer rows).
    """
    floor = max(1, int(floor))
    best = 1
    k = 1
    while True:
        for m in (1, 2, 5):
            f = m * k
            if n_steps / (floor * f) >= rows:
                best = f
            else:
                return floor * best
        k *= 10


@dataclass(frozen=True)
class Estimate:
    """What a run will write.

    Attributes
    ----------
    what : str
        The file or run.
    rows : int
        Rows.
    columns : int
        Columns.
    fmt : str
        Format (:data:`FORMATS`).
    nbytes : int
        Estimated bytes (an upper bound).
    """

    what: str
    rows: int
    columns: int
    fmt: str
    nbytes: int

    def describe(self) -> str:
        """One line: bytes, rows x columns, format."""
        return (f"{self.what}: about {human_bytes(self.nbytes)} ({self.rows} rows x {self.columns} columns, "
                f"{self.fmt} <= {BYTES_PER_VALUE[self.fmt] * self.columns} B/row)")


def human_bytes(n: float) -> str:
    """Bytes as kB/MB/GB/TB (powers of 1000).

    Parameters
    ----------
    n : float
        Bytes.

    Returns
    -------
    str
        E.g. ``"1.7 MB"``.
    """
    for unit, f in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= f:
            return f"{n / f:.3g} {unit}"
    return f"{int(n)} B"


def rows_of(n_steps: int, decimate: int) -> int:
    """Rows written for ``n_steps`` steps, every ``decimate``-th plus the last (heli_sim's rule).

    Parameters
    ----------
    n_steps : int
        Steps (or samples).
    decimate : int
        Row every this many steps (>= 1).

    Returns
    -------
    int
        ``n_steps // decimate + 1`` plus one when the last step is not on the grid.
    """
    d = max(1, int(decimate))
    return n_steps // d + 1 + (1 if n_steps % d else 0)


def estimate(what: str, t_end: float, step: float, decimate: int, fmt: str,
             columns: int = len(signals.CSV_COLUMNS)) -> Estimate:
    """Estimate the bytes one trajectory file will take.

    Parameters
    ----------
    what : str
        The file or run (for messages).
    t_end : float
        End time (s).
    step : float
        Time between steps (s): ``sim.dt`` in continuous mode, the sample period in sampled/rig mode.
    decimate : int
        A row every ``decimate``-th step.
    fmt : str
        One of :data:`FORMATS`.
    columns : int
        Columns per row.

    Returns
    -------
    Estimate
        Rows and bytes (an upper bound for the format).

    Raises
    ------
    ValueError
        ``fmt`` unknown, ``t_end`` or ``step`` not positive and finite.
    """
    if fmt not in FORMATS:
        raise ValueError(f"fmt: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    if not (math.isfinite(t_end) and math.isfinite(step) and t_end > 0 and step > 0):
        raise ValueError(f"t_end, step: expected positive finite numbers, got {t_end!r}, {step!r}")
    n = int(round(t_end / step))
    rows = rows_of(n, decimate)
    return Estimate(what, rows, columns, fmt, rows * columns * BYTES_PER_VALUE[fmt] + FILE_OVERHEAD_BYTES)


def guard(estimates: Iterable[Estimate], max_mb: float, hint: str) -> int:
    """Refuse a run whose files would exceed the bound.

    Parameters
    ----------
    estimates : iterable of Estimate
        Every file the run writes.
    max_mb : float
        Bound in MB (1e6 bytes); ``inf`` disables the guard.
    hint : str
        What to change, named in the message (e.g. ``"--max-output-mb, --decimate, sim.t_end or sim.dt"``).

    Returns
    -------
    int
        Total estimated bytes (within the bound).

    Raises
    ------
    OutputTooLarge
        Above the bound; the message has the estimate, the bound and ``hint``.
    """
    est = list(estimates)
    total = sum(e.nbytes for e in est)
    if total > max_mb * 1e6:
        parts = "; ".join(e.describe() for e in est)
        raise OutputTooLarge(f"refusing: this run would write about {human_bytes(total)} ({parts}), above the "
                             f"bound of {max_mb:g} MB (--max-output-mb); change {hint}")
    return total


# ------------------------------------------------------------------ writing --

def _metadata(columns: list[str], meta: dict[str, Any]) -> dict[bytes, bytes]:
    m = {"heli.units": json.dumps(column_units(columns)), "heli.manifest_input_hash": manifest_hash()}
    m.update({f"heli.{k}": v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()})
    return {k.encode(): str(v).encode() for k, v in m.items()}


def _schema(columns: list[str], meta: dict[str, Any]) -> Any:
    import pyarrow as pa

    return pa.schema([pa.field(c, pa.float64()) for c in columns], metadata=_metadata(columns, meta))


def write(path: str | Path, rows: np.ndarray, columns: Iterable[str] = signals.CSV_COLUMNS,
          meta: dict[str, Any] | None = None, fmt: str | None = None) -> Path:
    """Write trajectory rows as Parquet (with units and hashes as metadata) or CSV.

    Parameters
    ----------
    path : str or Path
        Output file; its suffix selects the format unless ``fmt`` is given.
    rows : ndarray, shape (N, C)
        The rows.
    columns : iterable of str
        The ``C`` column names (first :data:`models.signals.CSV_COLUMNS`).
    meta : dict, optional
        Further metadata (``scenario_sha256``, ``source``, ``decimate``, ``dt``, ...).
    fmt : str, optional
        ``"parquet"`` or ``"csv"``.

    Returns
    -------
    Path
        The file written.
    """
    p = Path(path)
    cols = list(columns)
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != len(cols):
        raise ValueError(f"rows: expected shape (N, {len(cols)}), got {rows.shape}")
    fmt = fmt or format_of(p)
    p.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "csv":
        with p.open("w", encoding="ascii") as fh:
            fh.write(",".join(cols) + "\n")
            for r in rows:
                fh.write(",".join(f"{v:.17g}" for v in r) + "\n")
        return p
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_arrays([pa.array(rows[:, i]) for i in range(len(cols))], schema=_schema(cols, meta or {}))
    pq.write_table(table, p, compression=COMPRESSION, use_dictionary=False)
    return p


def format_of(path: Path) -> str:
    """The format of a trajectory file, from its suffix.

    Parameters
    ----------
    path : Path
        ``*.parquet`` or ``*.csv``.

    Returns
    -------
    str
        One of :data:`FORMATS`.

    Raises
    ------
    TrajectoryError
        Any other suffix.
    """
    for fmt, suf in SUFFIX.items():
        if Path(path).suffix.lower() == suf:
            return fmt
    raise TrajectoryError(f"{path}: expected a .parquet or .csv trajectory file")


@dataclass
class Streamed:
    """Rows streamed from a C program's CSV into a file.

    Attributes
    ----------
    columns : list of str
        Header of the stream.
    rows : ndarray, shape (N, len(columns))
        Every row of the stream (full resolution; the file may hold fewer).
    written : int
        Rows written to the file.
    """

    columns: list[str]
    rows: np.ndarray
    written: int


def stream_csv(src: IO[bytes], path: Path, meta: dict[str, Any], fmt: str = "parquet", keep_every: int = 1,
               on_time: Callable[[float], None] | None = None, keep_rows: bool = False) -> Streamed:
    """Stream a CSV (a C program's standard output) into a Parquet or CSV file, batch by batch.

    No temporary file: each record batch read from ``src`` is written out (every
    ``keep_every``-th row of the stream, and the last) before the next is read.

    Parameters
    ----------
    src : binary file object
        The CSV stream (header line first).
    path : Path
        Output file.
    meta : dict
        Metadata (see :func:`write`; ``decimate`` should already include ``keep_every``).
    fmt : str
        ``"parquet"`` or ``"csv"``.
    keep_every : int
        Write every n-th row of the stream (and its last row).
    on_time : callable, optional
        Called with the last time ``t`` of each batch (a progress bar).
    keep_rows : bool
        Also return every row of the stream (for statistics at full resolution).

    Returns
    -------
    Streamed
        Header, the rows (all when ``keep_rows``, else the written ones) and the count written.

    Raises
    ------
    TrajectoryError
        The stream is empty or not numeric CSV.
    """
    import pyarrow as pa
    import pyarrow.csv as pcsv

    header = src.readline().decode("ascii", errors="replace").strip()
    if not header:
        raise TrajectoryError(f"{path}: the simulator wrote no CSV header")
    cols = header.split(",")
    try:  # every column float64 (never inferred from the first block: a column of zeros would become int64)
        reader = pcsv.open_csv(src, read_options=pcsv.ReadOptions(block_size=BLOCK_BYTES, column_names=cols),
                               convert_options=pcsv.ConvertOptions(null_values=[], strings_can_be_null=False,
                                                                   column_types={c: pa.float64() for c in cols}))
    except pa.ArrowInvalid as e:
        if "Empty CSV file" in str(e):
            raise TrajectoryError(f"{path}: the simulator wrote no rows") from None
        raise TrajectoryError(f"{path}: the simulator wrote no readable CSV ({e})") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    keep_every = max(1, int(keep_every))
    kept: list[np.ndarray] = []
    everything: list[np.ndarray] = []
    seen = 0
    last: np.ndarray | None = None
    writer: Any = None
    fh: IO[str] | None = None
    written = 0
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            schema = _schema(cols, meta)
            writer = pq.ParquetWriter(path, schema, compression=COMPRESSION, use_dictionary=False)
        else:
            fh = path.open("w", encoding="ascii")
            fh.write(",".join(cols) + "\n")

        pending: list[np.ndarray] = []

        def flush() -> None:
            if pending:
                b = np.vstack(pending)
                pending.clear()
                writer.write_table(pa.Table.from_arrays([pa.array(b[:, i]) for i in range(len(cols))],
                                                        schema=schema))

        def emit(block: np.ndarray) -> None:
            nonlocal written
            if not block.shape[0]:
                return
            if writer is not None:  # row groups of ROW_GROUP_ROWS rows: few footers, a small file
                pending.append(block)
                if sum(b.shape[0] for b in pending) >= ROW_GROUP_ROWS:
                    flush()
            else:
                assert fh is not None
                for r in block:
                    fh.write(",".join(f"{v:.17g}" for v in r) + "\n")
            written += block.shape[0]
            if not keep_rows:
                kept.append(block)

        while True:
            try:
                batch = reader.read_next_batch()
            except StopIteration:
                break
            except pa.ArrowInvalid as e:
                raise TrajectoryError(f"{path}: malformed row in the simulator's CSV: {e}") from None
            block = np.column_stack([batch.column(i).to_numpy(zero_copy_only=False).astype(np.float64)
                                     for i in range(len(cols))]) if batch.num_rows else np.zeros((0, len(cols)))
            if not block.shape[0]:
                continue
            if keep_rows:
                everything.append(block)
            idx = np.arange(seen, seen + block.shape[0])
            sel = block[idx % keep_every == 0]
            seen += block.shape[0]
            last = block[-1:]
            last_on_grid = (seen - 1) % keep_every == 0
            emit(sel)
            if on_time is not None:
                on_time(float(block[-1, 0]))
            if last_on_grid:
                last = None
        if last is not None:
            emit(last)
        if writer is not None:
            flush()
    finally:
        if writer is not None:
            writer.close()
        if fh is not None:
            fh.close()
    if seen == 0:
        raise TrajectoryError(f"{path}: the simulator wrote no rows")
    parts = everything if keep_rows else kept
    return Streamed(cols, np.vstack(parts), written)


# ------------------------------------------------------------------ reading --

def read(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, str]]:
    """Read a trajectory file (Parquet or CSV) whose first columns are CSV_COLUMNS.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    rows : ndarray, shape (N, len(CSV_COLUMNS))
        The CSV_COLUMNS part.
    extra : dict of str to ndarray, shape (N,)
        Every further column by name.
    meta : dict of str to str
        The ``heli.*`` metadata without the prefix (empty for CSV).

    Raises
    ------
    TrajectoryError
        Missing file, columns not starting with CSV_COLUMNS, unreadable.
    """
    p = Path(path)
    fmt = format_of(p)
    if not p.exists():
        raise TrajectoryError(f"{p}: no such file")
    if fmt == "csv":
        from heli_ptc.tools.reference import CsvError, read_log

        try:
            rows, extra = read_log(p)
        except CsvError as e:
            raise TrajectoryError(str(e)) from None
        return rows, extra, {}
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(p)
    except (pa.ArrowException, OSError) as e:
        raise TrajectoryError(f"{p}: not a readable Parquet file ({e})") from None
    cols = table.column_names
    n = len(signals.CSV_COLUMNS)
    if tuple(cols[:n]) != signals.CSV_COLUMNS:
        raise TrajectoryError(f"{p}: columns do not start with CSV_COLUMNS: {','.join(cols)[:120]!r}")
    data = np.column_stack([table.column(i).to_numpy().astype(np.float64) for i in range(len(cols))]) \
        if table.num_rows else np.zeros((0, len(cols)))
    raw = table.schema.metadata or {}
    meta = {k.decode()[5:]: v.decode() for k, v in raw.items() if k.startswith(b"heli.")}
    return data[:, :n], {c: data[:, n + i] for i, c in enumerate(cols[n:])}, meta
