"""A minimal ``generate`` output directory for the driver tests: manifest.json and hole_<id>.csv files."""

from __future__ import annotations

import json
from pathlib import Path

from dmpctl.io.generated import hole_csv
from dmpctl.scenario import UR_JOINTS


def write_generate_dir(path: Path, trajectories: dict) -> Path:
    """One hole_<id>.csv per ``{hole_id: (t, Q, Qd)}`` and the manifest listing them."""
    entries = []
    for hole_id, (t, Q, Qd) in trajectories.items():
        (path / f"hole_{hole_id}.csv").write_bytes(hole_csv(t, Q, Qd, list(UR_JOINTS)))
        entries.append(
            {"hole_id": hole_id, "file": f"hole_{hole_id}.csv", "samples": len(t), "duration_s": t[-1]}
        )
    manifest = {
        "format": "dmpctl.manifest", "version": 1, "model": {"path": "model.json", "sha256": "0" * 64},
        "space": "joint", "joint_names": list(UR_JOINTS), "dt": 0.01, "trajectories": entries,
        "refused": [], "unreachable": [], "provenance": {"tool": "test", "command": "test"},
    }  # fmt: skip
    (path / "manifest.json").write_text(json.dumps(manifest))
    return path
