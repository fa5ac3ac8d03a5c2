"""``history.csv``: run.h5's history as one table for a spreadsheet, one row per record.

Columns: every history column of run.h5 (coupling.runfile), a tensor or vector column spread over one
column per component (``mean_cauchy_xx``, ``mean_cauchy_xy``, ..., ``worker_runs_0``, ...), then the boundary
forces of every node set (``force_<set>_x``, ``force_<set>_y``). An empty cell is a value the record does not
have (the reference record's residual and forces: it has no solve).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from coupling.errors import RunFileError
from coupling.runfile import RunData, _stack_rows

HISTORY_CSV = "history.csv"
AXES = "xy"


def history_columns(data: RunData) -> dict[str, np.ndarray]:
    """The table's columns, by name, each (n_records,)."""
    columns: dict[str, np.ndarray] = {}
    for name, rows in data.history.items():
        values = _stack_rows(rows)  # worker_runs of a run resumed with more workers: zero-padded
        if values.ndim == 1:
            columns[name] = values
        elif values.ndim == 2:
            columns.update({f"{name}_{k}": values[:, k] for k in range(values.shape[1])})
        else:  # (n, 2, 2): a tensor, by its components' axes
            for i in range(2):
                columns.update({f"{name}_{AXES[i]}{AXES[j]}": values[:, i, j] for j in range(2)})
    for name in data.boundary_forces:
        forces = data.forces(name)
        columns.update({f"force_{name}_{AXES[k]}": forces[:, k] for k in range(2)})
    return columns


def _cell(value) -> str:
    value = value.item() if isinstance(value, np.generic) else value
    if isinstance(value, bool | int):
        return str(int(value))
    return "" if not np.isfinite(value) else repr(float(value))


def write_history_csv(path: Path, data: RunData) -> Path:
    """Write ``data``'s history to ``path`` (atomically); raises RunFileError naming it when it cannot."""
    path = Path(path)
    columns = history_columns(data)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(columns)
            for row in zip(*columns.values(), strict=True):
                writer.writerow([_cell(v) for v in row])
        os.replace(tmp, path)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        raise RunFileError(f"{path}: cannot write the history table ({error.strerror or error})") from None
    return path
