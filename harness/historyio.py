"""History files: CSV with a header naming the columns t, x, y, z, psi (mission frame, s, m, rad), and
optionally vx, vy, vz (the broadcast ground velocity, m/s): then Y is (N, 7).

Columns may come in any order; every other row is one sample. A bad file raises
:class:`HistoryFileError` naming the file and the line, e.g. ``h.csv: line 7: psi: not a number: 'abc'``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from roost.errors import InputError

COLUMNS = ("t", "x", "y", "z", "psi")
VELOCITY = ("vx", "vy", "vz")
WITH_VELOCITY = COLUMNS + VELOCITY


def _layout(header: list[str]) -> tuple[str, ...] | None:
    """The column set the header names (in any order), or None."""
    for cols in (COLUMNS, WITH_VELOCITY):
        if sorted(header) == sorted(cols):
            return cols
    return None


class HistoryFileError(InputError):
    """A history file that cannot be read; the message names the file and the line."""


def write(path: str | Path, t, Y) -> None:
    """Write samples ``t`` (N,) and ``Y`` (N, 4) = [x, y, z, ψ] or (N, 7) with the velocity, with 12
    significant digits.

    12 digits keep 10⁻¹⁰ m of a kilometre, far below any noise or the wire's own resolution
    (GLOBAL_POSITION_INT: 1e-7 degree, about 1 cm), and parse three times faster than the 17 of an
    exact round trip."""
    t = np.asarray(t, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if t.ndim != 1 or Y.shape not in ((t.size, 4), (t.size, 7)):
        raise InputError(f"history to write must be t (N,) and Y (N, 4) or (N, 7), got {t.shape} and {Y.shape}")
    rows = np.column_stack([t, Y]).tolist()
    text = ",".join(COLUMNS if Y.shape[1] == 4 else WITH_VELOCITY) + "\n" + "".join(",".join(f"{v:.12g}" for v in row) + "\n" for row in rows)
    try:
        Path(path).write_text(text)
    except OSError as exc:
        raise HistoryFileError(f"{path}: cannot write: {exc.strerror or exc}") from None


def read(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(t, Y) from a history file; see the module docstring for the format."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise HistoryFileError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    return parse(text, str(path))


def parse(text: str, source: str = "<history>") -> tuple[np.ndarray, np.ndarray]:
    fast = _parse_fast(text)
    if fast is not None:
        return fast
    # Line by line: slower, and finds the first bad line and says what is wrong with it.
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise HistoryFileError(f"{source}: line 1: missing header {','.join(COLUMNS)}")
    header = [h.strip() for h in lines[0].split(",")]
    cols = _layout(header)
    if cols is None:
        raise HistoryFileError(f"{source}: line 1: header must name the columns {','.join(COLUMNS)} "
                               f"(and optionally {','.join(VELOCITY)}), got {lines[0].strip()!r}")
    data = _parse_rows(lines, header, source)
    if data.shape[0] == 0:
        raise HistoryFileError(f"{source}: no samples after the header")
    return _columns(data, header, cols)


def _columns(data: np.ndarray, header: list[str], cols: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    if header != list(cols):
        data = data[:, [header.index(c) for c in cols]]
    return data[:, 0].copy(), data[:, 1:].copy()


def _parse_fast(text: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The whole body by numpy's C parser in one call, or None for anything it does not take (then
    the line-by-line parser decides). np.loadtxt is stricter than float() (no underscores, no
    ragged rows, no blank-but-not-empty lines) and gives the same, correctly rounded, values."""
    head, _, body = text.partition("\n")
    if not head.isascii() or not head.isprintable():
        return None
    header = [h.strip() for h in head.split(",")]
    cols = _layout(header)
    if cols is None:
        return None
    body = body.rstrip()
    if not body:
        return None
    try:
        data = np.loadtxt(body.split("\n"), delimiter=",", comments=None, ndmin=2, dtype=float)
    except ValueError:
        return None
    if data.shape[1] != len(cols) or not np.isfinite(data).all():
        return None
    return _columns(data, header, cols)


def _parse_rows(lines: list[str], header: list[str], source: str) -> np.ndarray:
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(header):
            raise HistoryFileError(f"{source}: line {n}: expected {len(header)} columns, got {len(cells)}")
        row = []
        for name, cell in zip(header, cells):
            try:
                value = float(cell)
            except ValueError:
                raise HistoryFileError(f"{source}: line {n}: {name}: not a number: {cell.strip()!r}") from None
            if not math.isfinite(value):
                raise HistoryFileError(f"{source}: line {n}: {name}: must be finite, got {cell.strip()}")
            row.append(value)
        rows.append(row)
    return np.array(rows, dtype=float).reshape(-1, len(header))
