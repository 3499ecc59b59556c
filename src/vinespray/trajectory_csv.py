"""The trajectory of a run as CSV: one row per control step, one column per value.

Vector columns are split: ``q_1 .. q_7``, ``p_spray_x/y/z``, ``p_star_x/z``. ``status`` is the
index of :class:`vinespray.controller.Status` (0 running, 1 degraded, 2 stopping, 3 stopped,
4 finished). Units are in ``docs/trajectory.md`` and in :data:`vinespray.runlog.COLUMNS`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vinespray.controller.types import FloatArray
from vinespray.io_util import atomic_write

_SUFFIXES = {2: ("x", "z"), 3: ("x", "y", "z")}


def column_names(columns: dict[str, FloatArray]) -> list[str]:
    """Flat CSV header for the run's columns."""
    names: list[str] = []
    for name, values in columns.items():
        width = 1 if values.ndim == 1 else values.shape[1]
        if width == 1:
            names.append(name)
        elif name.startswith("q"):  # joints: q_meas_1 .. q_meas_7, qdot_cmd_1 ..
            names += [f"{name}_{i + 1}" for i in range(width)]
        else:
            names += [f"{name}_{s}" for s in _SUFFIXES[width]]
    return names


def write_trajectory_csv(columns: dict[str, FloatArray], path: Path) -> Path:
    """Write the columns to ``path`` (atomically)."""
    table = np.column_stack([v if v.ndim == 2 else v[:, None] for v in columns.values()])
    with atomic_write(path) as fh:
        np.savetxt(
            fh,
            table,
            delimiter=",",
            fmt="%.9g",
            header=",".join(column_names(columns)),
            comments="",
        )
    return path


def read_trajectory_csv(path: Path) -> dict[str, FloatArray]:
    """Read a trajectory CSV back as flat columns (name -> (K,))."""
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}
