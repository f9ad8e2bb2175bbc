"""Synthetic execution logs, as execute writes them, for the evaluate and corrections tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from dmpctl.stages.execute import LOG_COLUMNS


def write_log(
    run: Path, strategy: str, hole_id: int, radius: float, angle: float, success: bool, **over
) -> Path:
    """One execution log pair as execute writes it (JSON + tick CSV), with a plausible trace."""
    folder = run / strategy
    folder.mkdir(parents=True, exist_ok=True)
    n = 50
    t = 0.01 * np.arange(n)
    depth = np.linspace(-0.01, 0.02 if success else 0.0005, n)
    table = np.zeros((n, len(LOG_COLUMNS)))
    table[:, LOG_COLUMNS.index("t")] = t
    table[:, LOG_COLUMNS.index("s")] = t
    table[:, LOG_COLUMNS.index("rate")] = 1.0
    table[:, LOG_COLUMNS.index("fz")] = np.where(depth > 0, 5.0, 0.0)
    table[:, LOG_COLUMNS.index("depth_m")] = depth
    pd.DataFrame(table, columns=LOG_COLUMNS).to_csv(folder / f"hole_{hole_id}.csv", index=False)
    doc = {
        "format": "dmpctl.execlog", "version": 2, "strategy": strategy, "iteration": 1, "duration_s": float(t[-1] + 0.01),
        "hole": {"hole_id": hole_id, "radius_mm": radius, "angle_deg": angle, "x": 0.0, "y": -0.45, "z": 0.03},
        "trajectory": "hole.csv", "log_file": f"hole_{hole_id}.csv", "success": success,
        "reason": "success" if success else "missed", "detail": "synthetic", "outcome": "completed", "stop": "",
        "protective_stop": False, "final_depth_m": float(depth[-1]), "final_lateral_m": 0.0004 if success else 0.002,
        "peak_force_n": 5.0, "criteria": {"min_depth_m": 0.018, "max_lateral_m": 0.00095, "demonstrated_depth_m": 0.02},
        "settings": {}, "provenance": {"tool": "test"},
    }  # fmt: skip
    doc.update(over)
    path = folder / f"hole_{hole_id}.json"
    path.write_text(json.dumps(doc))
    return path
