"""How straight the generated insertions are, per forcing-term scaling and space (the off-axis table of docs/design/results.md).

Records the make-demo demonstrations in the simulation (teacher seed 1, robot seed 0), fits them five ways
(joint and task space, each with g-y0 and none scaling, and joint space with amplitude scaling) and reports
generate's off-axis deviation (largest horizontal distance of the tool point from the hole axis over the
last 30 mm of the approach) on the thesis grid. No execution: this is about the trajectories.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from dmpctl.robot.model import RobotModel
from dmpctl.sim.errors import SimErrors
from dmpctl.stages.convert import convert
from dmpctl.stages.fit import FitOptions, fit
from dmpctl.stages.generate import GenerateOptions, generate
from dmpctl.stages.record import record_sim

VARIANTS = (
    ("joint space, --scaling g-y0", FitOptions(plots=False, scaling="g-y0")),
    ("joint space, --scaling none", FitOptions(plots=False, scaling="none")),
    ("joint space, --scaling amplitude", FitOptions(plots=False, scaling="amplitude")),
    ("task space, --scaling g-y0", FitOptions(plots=False, space="task", scaling="g-y0")),
    ("task space, --scaling none", FitOptions(plots=False, space="task", scaling="none")),
)


def run() -> list[dict]:
    robot = RobotModel.load()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        record_sim(tmp / "bags", demos=6, seed=1, errors=SimErrors(seed=0))
        convert(sorted((tmp / "bags").glob("demo_*")), tmp / "task", robot)
        tasks = sorted((tmp / "task").glob("*.csv"))
        for k, (name, options) in enumerate(VARIANTS):
            model = tmp / f"model_{k}.json"
            fit(tasks, model, options, robot=robot)
            summary = generate(model, tmp / f"holes_{k}", GenerateOptions(plots=False))
            for r in summary["per_radius"]:
                rows.append({
                    "name": f"off-axis at {r['radius_mm']:g} mm, {name}", "value": r["max_axis_deviation_mm"],
                    "unit": "mm", "note": f"max over {r['generated']} holes; make demo's demonstrations",
                })  # fmt: skip
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
