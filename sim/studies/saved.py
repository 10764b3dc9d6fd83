"""A saved run folder read back (``metrics.json`` and ``trace.parquet``, as ``emrac-sim
run`` and ``robustness`` write them): what ``report`` and the claims' experiments read."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tracks import InputError


@dataclass
class SavedRun:
    """A run folder read back: its metrics, trace columns and control period (s)."""

    folder: Path
    metrics: dict
    columns: dict[str, np.ndarray]
    period: float

    @property
    def name(self) -> str:
        return self.metrics["scenario"]

    @classmethod
    def load(cls, folder: Path) -> SavedRun:
        folder = Path(folder)
        metrics_path, trace_path = folder / "metrics.json", folder / "trace.parquet"
        if not folder.is_dir():
            raise InputError(folder, "no such run folder")
        if not metrics_path.is_file() or not trace_path.is_file():
            raise InputError(folder, "no run here: a run folder holds metrics.json and "
                             "trace.parquet (`emrac-sim run` writes them)")
        try:
            metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
            import pyarrow.parquet as pq

            table = pq.read_table(trace_path)
        except (OSError, ValueError) as exc:
            raise InputError(folder, f"cannot read the run ({exc})") from None
        meta = table.schema.metadata or {}
        period = float(meta.get(b"control_period", b"0.01"))
        columns = {name: table.column(name).to_numpy() for name in table.column_names}
        if "time" not in columns or not isinstance(metrics, dict) or "scenario" not in metrics:
            raise InputError(folder, "not a run's outputs (no time column or scenario)")
        return cls(folder, metrics, columns, period)
