"""Experiment recordings: a crash-safe writer and a validating reader.

A recording is a plain-text file that describes itself::

    # labkit-recording 1
    # source = "emulator"
    # T1 = 0.028
    # columns = ["t", "seq", "x"]
    # units = {"t": "s", "seq": "1", "x": "m"}
    0.0 0 0.0
    0.028 1 1.5e-05

The first line names the format and its version; each header line is ``# key = value``
with the value in JSON; every data line holds one number per column (``nan`` for a
value not known), separated by spaces. ``columns``, ``units`` and ``source`` are
required; ``source`` says where the data came from (``"robot"``, ``"emulator"`` or
``"simulation"``) and is never anything else.

:class:`RecordingWriter` writes the header at once and every row from a thread of its
own, flushing each: a slow disk cannot stall a real-time loop, and a process killed
mid-run leaves a file that :func:`load` reads up to its last whole row. A last line
without its newline (a row cut by the kill) is dropped and the recording says so
(``truncated``); anything else wrong raises :class:`RecordingError` naming the file,
the line and what is wrong.
"""

from __future__ import annotations

import json
import math
import os
import queue
import threading
from pathlib import Path

import numpy as np

from labkit import _checks

__all__ = ["MAGIC", "SOURCES", "MAX_ROWS", "RecordingError", "Recording", "RecordingWriter", "load", "check_new"]

#: The first line of every recording: the format and its version.
MAGIC = "# labkit-recording 1"
#: Where a recording's data may come from.
SOURCES = ("robot", "emulator", "simulation")
#: Most rows :func:`load` reads: a day of 28 ms cycles, far beyond any experiment here.
MAX_ROWS = 4_000_000

_REQUIRED = ("columns", "units", "source")


class RecordingError(ValueError):
    """A recording that cannot be read: the message names the file, the line and the fault.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    line : int or None
        The line at fault, counted from 1 (``None`` for the file as a whole).
    message : str
        What is wrong.

    Attributes
    ----------
    path, line
        As given.
    """

    def __init__(self, path, line, message):
        self.path, self.line = str(path), line
        where = f"{self.path}, line {line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


def _check_columns(columns, units) -> tuple[list[str], dict]:
    if not isinstance(columns, (list, tuple)) or not columns or \
            not all(isinstance(c, str) and c.isidentifier() for c in columns):
        raise ValueError(f"columns must be a non-empty list of names (identifiers), got {columns!r}")
    if len(set(columns)) != len(columns):
        raise ValueError(f"columns must not repeat a name, got {list(columns)}")
    if not isinstance(units, dict) or set(units) != set(columns) or \
            not all(isinstance(u, str) for u in units.values()):
        raise ValueError(f"units must give a unit (a string) for each of the columns {list(columns)}, got {units!r}")
    return list(columns), dict(units)


def check_new(path) -> Path:
    """A path a recording can be created at: new, in a folder that exists and can be written into.

    Checked before an experiment starts, so that it does not move the arm and then
    fail to record (the writer itself still never overwrites a file).

    Parameters
    ----------
    path : str or os.PathLike
        Where the recording is to go.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    TypeError
        If ``path`` is not a path.
    FileExistsError
        If something is there already (a dangling link included).
    FileNotFoundError
        If its folder does not exist.
    PermissionError
        If its folder cannot be written into.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a path (str or os.PathLike), got {type(path).__name__}")
    path = Path(path)
    if os.path.lexists(path):
        raise FileExistsError(f"{path} exists: a recording is never overwritten")
    folder = path.absolute().parent
    if not folder.is_dir():
        raise FileNotFoundError(f"{path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise PermissionError(f"{path}: the folder {folder} cannot be written into")
    return path


class Recording:
    """What :func:`load` read: the header and one array per column.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    meta : dict
        The header (``columns``, ``units``, ``source`` and whatever else was written).
    data : dict of str to ndarray
        Each column's values, one per row.
    truncated : bool
        The file ended inside a row (a writer killed mid-row), which was dropped.

    Attributes
    ----------
    path, meta, truncated
        As given.
    columns : list of str
        In the file's order.
    units : dict
        Column -> unit.
    source : str
        ``"robot"``, ``"emulator"`` or ``"simulation"``.
    """

    def __init__(self, path, meta, data, truncated=False):
        self.path = Path(path)
        self.meta = meta
        self._data = data
        self.truncated = bool(truncated)

    @property
    def columns(self) -> list[str]:
        """The column names, in the file's order."""
        return list(self.meta["columns"])

    @property
    def units(self) -> dict:
        """Column -> unit."""
        return dict(self.meta["units"])

    @property
    def source(self) -> str:
        """Where the data came from."""
        return self.meta["source"]

    def __len__(self) -> int:
        return len(next(iter(self._data.values())))

    def __getitem__(self, column: str) -> np.ndarray:
        if column not in self._data:
            raise KeyError(f"{column!r} is not a column of {self.path.name}; it has {self.columns}")
        return self._data[column]

    def __repr__(self) -> str:
        return f"Recording({self.path.name!r}, {len(self)} rows, source={self.source!r}, columns={self.columns})"


class RecordingWriter:
    """Writes a recording row by row, from a thread of its own, flushing every row.

    Use it as a context manager; leaving the block (normally or by an exception) writes
    what is queued and closes the file.

    Parameters
    ----------
    path : str or os.PathLike
        The file to create. An existing file is never overwritten.
    columns : sequence of str
        Column names (identifiers), in order.
    units : dict
        A unit (a string) for each column.
    source : str
        ``"robot"``, ``"emulator"`` or ``"simulation"``.
    **meta
        Further header entries (JSON-serialisable): T1, n, the controller and its gains…

    Raises
    ------
    TypeError
        If ``path`` is not a path, or a header value cannot be written as JSON.
    ValueError
        If the columns, units or source are wrong, or a header key repeats a required one.
    FileExistsError
        If ``path`` exists.
    """

    def __init__(self, path, columns, units, source, **meta):
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"path must be a path (str or os.PathLike), got {type(path).__name__}")
        columns, units = _check_columns(columns, units)
        _checks.choice("source", source, SOURCES)
        header = {"source": source, **meta, "columns": columns, "units": units}
        lines = [MAGIC]
        for key, value in header.items():
            if not key.isidentifier():
                raise ValueError(f"header keys must be identifiers, got {key!r}")
            try:
                lines.append(f"# {key} = {json.dumps(value, allow_nan=False)}")
            except (TypeError, ValueError) as exc:
                raise TypeError(f"header value {key} cannot be written as JSON: {exc}") from None
        self.path = Path(path)
        self.columns = columns
        self._file = open(self.path, "x", encoding="utf-8")  # "x": never overwrite a recording
        self._file.write("\n".join(lines) + "\n")
        self._file.flush()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: BaseException | None = None
        self.rows = 0
        self._thread = threading.Thread(target=self._drain, name=f"recording {self.path.name}", daemon=True)
        self._thread.start()

    def append(self, row) -> None:
        """Queue one row: a value per column, in order, or a dict by column name.

        Parameters
        ----------
        row : sequence of float or dict
            Real numbers (NaN for a value not known).

        Raises
        ------
        TypeError
            If a value is not a real number.
        ValueError
            If the row has the wrong columns, or the writer is closed or failed.
        """
        if self._file is None:
            raise ValueError(f"the recording {self.path} is closed")
        if self._error is not None:
            raise ValueError(f"the recording {self.path} could not be written: {self._error}")
        if isinstance(row, dict):
            if set(row) != set(self.columns):
                raise ValueError(f"row must give each of the columns {self.columns}, got {sorted(row)}")
            row = [row[c] for c in self.columns]
        values = _checks.real_values("row", row, allow_nan=True, allow_inf=True)
        if values.shape != (len(self.columns),):
            raise ValueError(f"row must hold {len(self.columns)} values, got shape {values.shape}")
        # repr of a float reads back as the same float
        self._queue.put(" ".join(repr(float(v)) if not math.isnan(v) else "nan" for v in values) + "\n")
        self.rows += 1

    def _drain(self) -> None:
        while True:
            line = self._queue.get()
            if line is None:
                return
            try:
                self._file.write(line)
                self._file.flush()
            except OSError as exc:  # a full disk: kept, and reported by the next append
                self._error = exc

    def close(self) -> None:
        """Write what is queued and close the file (a second call does nothing)."""
        if self._file is None:
            return
        self._queue.put(None)
        self._thread.join()
        self._file.close()
        self._file = None

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _header(path: Path, lines: list[str]) -> tuple[dict, int]:
    """The header's entries and the number of lines it takes, or raise."""
    if not lines or lines[0].rstrip("\n") != MAGIC:
        raise RecordingError(path, 1, f"not a labkit recording: the first line must be {MAGIC!r}")
    meta, k = {}, 1
    while k < len(lines) and lines[k].startswith("#"):
        text = lines[k].rstrip("\n")[1:].strip()
        key, sep, value = text.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise RecordingError(path, k + 1, f"a header line must read '# key = value', got {lines[k].rstrip()!r}")
        try:
            meta[key] = json.loads(value)
        except ValueError as exc:
            raise RecordingError(path, k + 1, f"the value of {key} is not JSON: {exc}") from None
        k += 1
    for key in _REQUIRED:
        if key not in meta:  # reported at the header's last line
            raise RecordingError(path, k, f"the header has no {key!r} entry")
    try:
        _check_columns(meta["columns"], meta["units"])
    except ValueError as exc:
        raise RecordingError(path, None, f"bad header: {exc}") from None
    if meta["source"] not in SOURCES:
        raise RecordingError(path, None, f"source must be one of {list(SOURCES)}, got {meta['source']!r}")
    return meta, k


def load(path) -> Recording:
    """Read and check a recording.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    Recording
        ``rec.meta`` is the header, ``rec["seq"]`` a column as a numpy array.

    Raises
    ------
    TypeError
        If ``path`` is not a path.
    FileNotFoundError
        If there is no such file.
    RecordingError
        If the file is not a well-formed recording: the message names the line.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a path (str or os.PathLike), got {type(path).__name__}")
    path = Path(path)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except IsADirectoryError:
        raise RecordingError(path, None, "is a folder, not a recording") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RecordingError(path, _text_line(raw, exc.start), "is not UTF-8 text") from None
    lines = text.splitlines(keepends=True)
    meta, start = _header(path, lines)
    truncated = bool(lines) and start < len(lines) and not lines[-1].endswith("\n")
    body = lines[start:len(lines) - truncated]
    if len(body) > MAX_ROWS:
        raise RecordingError(path, None, f"holds {len(body):,} rows; the limit is {MAX_ROWS:,}")
    ncol = len(meta["columns"])
    values = np.empty((len(body), ncol))
    for i, line in enumerate(body):
        fields = line.split()
        if len(fields) != ncol:
            raise RecordingError(path, start + i + 1, f"{len(fields)} values where the header has {ncol} columns")
        try:
            values[i] = [float(v) for v in fields]
        except ValueError:
            bad = next(v for v in fields if not _is_float(v))
            raise RecordingError(path, start + i + 1, f"{bad!r} is not a number") from None
    data = {c: values[:, j].copy() for j, c in enumerate(meta["columns"])}
    if "seq" in data and not np.all(np.isfinite(data["seq"]) & (data["seq"] == np.round(data["seq"]))):
        row = int(np.flatnonzero(~(np.isfinite(data["seq"]) & (data["seq"] == np.round(data["seq"]))))[0])
        raise RecordingError(path, start + row + 1, "a sequence number must be a whole number")
    return Recording(path, meta, data, truncated)


def _text_line(raw: bytes, offset: int) -> int:
    """The line (from 1) of byte ``offset`` in ``raw``."""
    return raw.count(b"\n", 0, offset) + 1


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
