"""Flight logs for system identification: validation, NPZ and CSV files.

A flight is ``(t, xs, us)``: times ``t`` (T,) in seconds, uniformly sampled and strictly
increasing; states ``xs`` (T, 13) in the core's layout ``[p, q_wxyz, v_body, w_body]``
(or (T, 13 + n) with measured rotor speeds appended); rotor speeds ``us`` (T, n) in rad/s,
held constant from one sample to the next (zero-order hold), >= 0.

Files:
- NPZ: arrays ``t``, ``x`` and ``u`` (as above).
- CSV: a header row naming the columns ``t, px, py, pz, qw, qx, qy, qz, vx, vy, vz,
  wx, wy, wz`` then ``u1 .. un`` (rotor speeds, rad/s), and optionally ``omega1 ..
  omegan`` (measured rotor speeds, for motor dynamics); column order is free, other
  columns are rejected. Units: SI (m, m/s in the body frame, rad/s).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = ["Flight", "STATE_COLUMNS", "check_flight", "load_flight", "save_flight"]

STATE_COLUMNS = (
    "px", "py", "pz", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
)  # fmt: skip


class Flight(NamedTuple):
    """A validated flight log (NumPy float64 arrays) and what validation dropped."""

    t: np.ndarray
    xs: np.ndarray
    us: np.ndarray
    valid: np.ndarray
    """(T,) bool: rows that are finite (non-finite rows are kept out of the fit)."""

    @property
    def dt(self) -> float:
        """Sampling period, s."""
        return float(np.median(np.diff(self.t)))

    @property
    def dropped(self) -> int:
        """Number of rows with non-finite values."""
        return int((~self.valid).sum())


def check_flight(t, xs, us, rel_tol: float = 0.01) -> Flight:
    """Validate a flight log; non-finite rows are marked invalid (and reported).

    Raises:
        ValueError: mismatched lengths, wrong shapes, too few samples, times not
            strictly increasing or not uniform, negative rotor speeds, or fewer than
            half of the rows finite.
    """
    t = np.asarray(t, dtype=np.float64)
    xs = np.asarray(xs, dtype=np.float64)
    us = np.asarray(us, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"t: expected shape (T,), got {t.shape}")
    if xs.ndim != 2 or xs.shape[1] < 13:
        raise ValueError(f"xs: expected shape (T, 13) or (T, 13 + n), got {xs.shape}")
    if us.ndim != 2 or us.shape[1] < 3:
        raise ValueError(f"us: expected shape (T, n) rotor speeds, got {us.shape}")
    if not (len(t) == len(xs) == len(us)):
        raise ValueError(
            f"t, xs, us: mismatched lengths {len(t)}, {len(xs)}, {len(us)} (one row per sample)"
        )
    if xs.shape[1] not in (13, 13 + us.shape[1]):
        raise ValueError(
            f"xs: {xs.shape[1]} columns do not fit {us.shape[1]} rotors (13 or 13 + n)"
        )
    if len(t) < 50:
        raise ValueError(f"t: need at least 50 samples to identify anything, got {len(t)}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t: times must be finite")
    dts = np.diff(t)
    if np.any(dts <= 0):
        i = int(np.argmax(dts <= 0))
        kind = "duplicated" if dts[i] == 0 else "decreasing"
        raise ValueError(f"t: times must be strictly increasing; {kind} at row {i + 1}")
    dt = np.median(dts)
    if np.max(np.abs(dts - dt)) > rel_tol * dt:
        raise ValueError(
            f"t: sampling must be uniform (median dt {dt:.6g} s, range {dts.min():.6g}"
            f" to {dts.max():.6g} s); resample the log first"
        )
    valid = np.all(np.isfinite(xs), axis=1) & np.all(np.isfinite(us), axis=1)
    if valid.sum() < 0.5 * len(t):
        raise ValueError(f"xs, us: only {valid.sum()} of {len(t)} rows are finite")
    if np.any(us[valid] < 0):
        raise ValueError("us: rotor speeds must be >= 0 rad/s (magnitudes, not signed)")
    qn = np.linalg.norm(xs[valid, 3:7], axis=1)
    if np.any(np.abs(qn - 1) > 0.05):
        raise ValueError("xs: quaternion columns 3..6 must be unit (w, x, y, z) quaternions")
    return Flight(t=t, xs=xs, us=us, valid=valid)


def _columns(n: int, rotor_states: bool):
    cols = ["t", *STATE_COLUMNS]
    if rotor_states:
        cols += [f"omega{i + 1}" for i in range(n)]
    return cols + [f"u{i + 1}" for i in range(n)]


def load_flight(path: str | os.PathLike) -> Flight:
    """Read and validate a flight log from ``.npz`` or ``.csv`` (see module docstring).

    Raises:
        ValueError: a missing file or a folder, an unsupported type, unreadable or
            malformed content (not UTF-8, no data rows, rows shorter than the header, bad
            numbers), or data :func:`check_flight` refuses; the message names the file.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"flight: {str(path)!r} is a folder, not a file")
    if not path.exists():
        raise ValueError(f"flight: no such file {str(path)!r}")
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = {"t", "x", "u"} - set(data.files)
                if missing:
                    raise ValueError(
                        f"flight: {path} lacks arrays {sorted(missing)} (needs t, x, u)"
                    )
                t, x, u = data["t"], data["x"], data["u"]
        except (OSError, zipfile.BadZipFile, EOFError) as e:
            raise ValueError(f"flight: {path} is not a readable .npz file ({e})") from None
        return check_flight(t, x, u)
    if path.suffix == ".csv":
        return _load_csv(path)
    raise ValueError(f"flight: unsupported file type {path.suffix!r}; use .npz or .csv")


def _load_csv(path: Path) -> Flight:
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()  # a byte-order mark too
    except UnicodeDecodeError as e:
        raise ValueError(f"flight: {path} is not UTF-8 text ({e})") from None
    if not lines:
        raise ValueError(f"flight: {path} is empty")
    header = [h.strip() for h in lines[0].split(",")]
    u_cols = sorted((h for h in header if h.startswith("u") and h[1:].isdigit()), key=len)
    n = len(u_cols)
    rotor_states = any(h.startswith("omega") for h in header)
    expected = _columns(n, rotor_states)
    unknown = set(header) - set(expected)
    missing = set(expected) - set(header)
    if unknown or missing or n == 0 or len(header) != len(set(header)):
        raise ValueError(
            f"flight: {path} columns: missing {sorted(missing)}, unknown {sorted(unknown)}"
            f" (expected {expected}, each once)"
        )
    rows = [line for line in lines[1:] if line.strip()]
    if not rows:
        raise ValueError(f"flight: {path} has a header but no data rows")
    table = np.empty((len(rows), len(header)))
    for i, line in enumerate(rows):
        cells = line.split(",")
        if len(cells) != len(header):
            raise ValueError(
                f"flight: {path} line {i + 2}: {len(cells)} values, the header has {len(header)}"
            )
        try:
            table[i] = [float(c) for c in cells]
        except ValueError:
            raise ValueError(f"flight: {path} line {i + 2}: not all values are numbers") from None
    col = {h: i for i, h in enumerate(header)}
    t = table[:, col["t"]]
    xs = table[:, [col[c] for c in expected[1 : len(expected) - n]]]
    us = table[:, [col[c] for c in expected[len(expected) - n :]]]
    return check_flight(t, xs, us)


def save_flight(t, xs, us, path: str | os.PathLike) -> Path:
    """Write a flight log as ``.npz`` or ``.csv`` (via a temporary file and a rename).

    The data first, the path last, as in :func:`quadjax.params.save_params`.
    """
    if isinstance(t, str | os.PathLike):
        raise TypeError("save_flight(t, xs, us, path): the path is the last argument")
    path = Path(path)
    t, xs, us = (np.asarray(a, dtype=np.float64) for a in (t, xs, us))
    tmp = path.with_name(path.name + ".tmp")
    if path.suffix == ".npz":
        with open(tmp, "wb") as fh:
            np.savez(fh, t=t, x=xs, u=us)
    elif path.suffix == ".csv":
        cols = _columns(us.shape[1], xs.shape[1] > 13)
        table = np.column_stack([t, xs, us])
        np.savetxt(tmp, table, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
    else:
        raise ValueError(f"flight: unsupported file type {path.suffix!r}; use .npz or .csv")
    os.replace(tmp, path)
    return path
