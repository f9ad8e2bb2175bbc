"""How the success-vs-radius trend depends on the simulated robot's error magnitude (the table of
docs/design/results.md, "Agreement with the thesis").

The calibration-error defaults of :mod:`dmpctl.sim.errors` were chosen so that the simulation reproduces the
thesis's rates; this runs make demo's whole chain (record 6 demos with teacher seed 1 → convert → fit
``--scaling none`` → generate the thesis grid → execute) on robot 0 with every calibration error (links,
joint zeros, hole estimate) at 0.5×, 1× and 2× the defaults, directions unchanged (:meth:`SimErrors.scaled`).
Printed: successes out of 8 per radius and strategy. ``python bench/bench_error_scale.py`` prints the table
alone; two workers, about a minute per scale.
"""

from __future__ import annotations

import collections
import sys
import tempfile
from pathlib import Path

SCALES = (0.5, 1.0, 2.0)
STRATEGIES = ("positional", "hybrid")


def success_per_radius(scale: float, workers: int = 2) -> dict[str, dict[float, tuple[int, int]]]:
    """{strategy: {radius_mm: (successes, holes)}} of make demo's chain on robot 0 scaled by ``scale``."""
    from dmpctl.robot.model import RobotModel
    from dmpctl.sim.errors import SimErrors
    from dmpctl.stages.convert import convert
    from dmpctl.stages.execute import execute_sim
    from dmpctl.stages.fit import FitOptions, fit
    from dmpctl.stages.generate import GenerateOptions, generate
    from dmpctl.stages.record import record_sim

    errors = SimErrors(seed=0).scaled(scale)
    with tempfile.TemporaryDirectory(prefix="dmpctl-bench-scale-") as tmp:
        cell = Path(tmp)
        record_sim(cell / "bags", demos=6, seed=1, errors=errors)
        robot = RobotModel.load()
        convert(sorted((cell / "bags").glob("demo_*")), cell / "task", robot)
        fit(sorted((cell / "task").glob("*.csv")), cell / "model.json", FitOptions(scaling="none", plots=False),
            robot=robot)  # fmt: skip
        generate(cell / "model.json", cell / "holes", GenerateOptions(skip_unreachable=True, plots=False))
        rows = execute_sim(cell / "holes", cell / "runs", strategy=",".join(STRATEGIES), workers=workers,
                           errors=errors)  # fmt: skip
    out: dict[str, dict[float, list[int]]] = collections.defaultdict(
        lambda: collections.defaultdict(lambda: [0, 0])
    )
    for r in rows:
        cnt = out[r["strategy"]][float(r["radius_mm"])]
        cnt[0] += bool(r["success"])
        cnt[1] += 1
    return {s: {radius: (c[0], c[1]) for radius, c in sorted(v.items())} for s, v in out.items()}


def run() -> list[dict]:
    rows = []
    for scale in SCALES:
        result = success_per_radius(scale)
        for strategy in STRATEGIES:
            per = result[strategy]
            total = sum(c[0] for c in per.values())
            counts = " ".join(str(c[0]) for c in per.values())
            radii = "/".join(f"{r:g}" for r in per)
            rows.append({
                "name": f"{strategy} successes at {scale:g}x calibration error", "value": total,
                "unit": f"of {sum(c[1] for c in per.values())}",
                "note": f"per radius {radii} mm: {counts} (of 8); robot 0, teacher 1",
            })  # fmt: skip
    return rows


if __name__ == "__main__":
    scales = [float(a) for a in sys.argv[1:]] or list(SCALES)
    for scale in scales:
        result = success_per_radius(scale)
        for strategy in STRATEGIES:
            per = result[strategy]
            print(f"{scale:g}x {strategy:10s} " + " ".join(f"{c[0]}/{c[1]}" for c in per.values()),
                  f"= {sum(c[0] for c in per.values())}/{sum(c[1] for c in per.values())}", flush=True)  # fmt: skip
