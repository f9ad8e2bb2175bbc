"""The pipeline's speed, in memory and as a user runs it.

In memory: fit time on the fixtures; generation per goal for 40 and 10,000 goals (IK included) against
movement_primitives 0.9.1 configuring and rolling out one DMP per goal; peak memory; writing 40 hole CSVs with
each CSV writer at hand (the choice of io/tables.py).

Whole process (``dmpctl`` commands in a fresh interpreter, best of 3, peak RSS from ``wait4``), side by side
with ``bench/mp_generate.py``, a plain movement_primitives + pandas script that configures, rolls out and
writes the same 40 CSVs: ``--help``, convert and fit on the 8 fixture demonstrations, generate on the thesis
grid, and batch grids of 1000 and 5000 holes in both output formats. Beside convert, fit and generate, the
time of importing alone what each of them imports (in its order): the share of a command that is importing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from dmpctl.dmp import DMPModel, batch_rollout, iter_batch_rollout
from dmpctl.io.generated import hole_csv
from dmpctl.models.file import load_model
from dmpctl.robot.ik import ik_batch
from dmpctl.robot.model import RobotModel
from dmpctl.stages.convert import convert
from dmpctl.stages.fit import FitOptions, fit
from dmpctl.stages.holes import hole_grid

ROOT = Path(__file__).resolve().parent.parent
DEMOS = sorted((ROOT / "fixtures" / "demos").glob("demo_*.csv"))
DMPCTL = Path(sys.executable).parent / "dmpctl"


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def random_goals(taught: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    r = rng.uniform(0.0, 0.15, k)
    a = rng.uniform(0, 2 * np.pi, k)
    return taught + np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(k)])


def ours_per_goal(model: DMPModel, robot, doc, P: np.ndarray) -> tuple[float, float]:
    """Seconds per goal for IK + batch rollout (positions and velocities), and peak MB of the rollout."""
    rot = doc.goal_rotation()
    q0, qg = doc.taught.q_start, doc.taught.q_goal

    def work():
        G, ok = ik_batch(robot, P, rot, qg)
        Y0 = np.repeat(q0[None], ok.sum(), 0)
        if len(P) <= 1000:
            batch_rollout(model, Y0, G[ok])
        else:  # chunked: the 10,000-goal set does not need 1.4 GB at once
            _, chunks = iter_batch_rollout(model, Y0, G[ok])
            for _ in chunks:
                pass

    seconds = best_of(work)
    tracemalloc.start()
    work()
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    return seconds / len(P), peak


def mp_per_goal(model: DMPModel, robot, doc, P: np.ndarray) -> float:
    """movement_primitives: one DMP configured and rolled out per goal (its RK4 step), same demo and basis."""
    from movement_primitives.dmp import DMP

    r = model
    t = np.arange(round(r.tau / r.dt) + 1) * r.dt
    from dmpctl.dmp import rollout

    demo = rollout(model, n_steps=len(t) - 1).y
    dmp = DMP(n_dims=demo.shape[1], execution_time=r.tau, dt=r.dt, n_weights_per_dim=r.n_basis)
    dmp.imitate(t, demo)
    rot = doc.goal_rotation()
    qg = doc.taught.q_goal
    G, ok = ik_batch(robot, P, rot, qg)

    def work():
        for g in G[ok]:
            dmp.configure(start_y=demo[0], goal_y=g)
            dmp.open_loop()

    return best_of(work, repeat=1) / len(P)


def ik_rows(robot, doc, P: np.ndarray) -> list[dict]:
    """Batch IK alone: time per goal and the worst FK(IK(p)) residual over the goals."""
    from dmpctl.robot.ik import rotation_angle

    rot = doc.goal_rotation()
    qg = doc.taught.q_goal
    sec = best_of(lambda: ik_batch(robot, P, rot, qg), repeat=5)
    Q, ok = ik_batch(robot, P, rot, qg)
    p, r = robot.fk_batch(Q[ok])
    ep = float(np.linalg.norm(p - P[ok], axis=1).max())
    er = float(np.max(rotation_angle(np.repeat(rot[None], ok.sum(), 0), r)))
    note = f"{ok.sum()} of {len(P)} solved; worst residual {ep:.1e} m, {er:.1e} rad"
    return [
        {
            "name": f"analytic IK per goal, {len(P)} goals",
            "value": sec / len(P) * 1e6,
            "unit": "µs",
            "note": note,
        }
    ]


def run() -> list[dict]:
    rows = []
    robot = RobotModel.load()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        convert(DEMOS, tmp / "task", robot)
        inputs = sorted((tmp / "task").glob("*.csv"))
        model_path = tmp / "model.json"
        sec = best_of(lambda: fit(inputs, model_path, FitOptions(plots=False), robot=robot))
        rows.append(
            {"name": "fit, 8 fixture demos (joint chain)", "value": sec, "unit": "s", "note": "best of 3"}
        )
        doc = load_model(model_path)
        joint = doc.joint
        taught = doc.taught.goal_position
        rng = np.random.default_rng(1)
        for k in (40, 10_000):
            P = random_goals(taught, k, rng)
            if k == 10_000:
                rows += ik_rows(robot, doc, P)
            ours, peak = ours_per_goal(joint, robot, doc, P)
            n_mp = min(k, 40)
            theirs = mp_per_goal(joint, robot, doc, P[:n_mp])
            rows += [
                {"name": f"generate per goal, {k} goals (IK + rollout)", "value": ours * 1e6, "unit": "µs",
                 "note": f"{joint.n_basis} basis, {joint.n_dof} joints, dt {joint.dt:g}"},
                {"name": f"movement_primitives per goal ({n_mp} goals timed)", "value": theirs * 1e6, "unit": "µs",
                 "note": "DMP.configure + open_loop (rk4-cython), same IK"},
                {"name": f"speed-up, {k} goals", "value": theirs / ours, "unit": "×", "note": "target ≥ 1000×"},
                {"name": f"peak rollout memory, {k} goals", "value": peak, "unit": "MB", "note": "tracemalloc"},
            ]  # fmt: skip
        # the I/O floor: writing 40 hole CSVs
        holes = hole_grid(taught)
        G, ok = ik_batch(robot, holes.positions, doc.goal_rotation(), doc.taught.q_goal)
        t, Y, Yd = batch_rollout(joint, np.repeat(doc.taught.q_start[None], ok.sum(), 0), G[ok])

        def write():
            for i in range(len(Y)):
                (tmp / f"hole_{i}.csv").write_bytes(hole_csv(t, Y[i], Yd[i], list(robot.joint_names)))

        rows.append({"name": "write 40 hole CSVs", "value": best_of(write), "unit": "s",
                     "note": f"{len(t)} rows × 13 columns each (orjson, dmpctl's writer)"})  # fmt: skip
        rows += writer_rows(t, Y, Yd, list(robot.joint_names))
        data = [hole_csv(t, Y[i], Yd[i], list(robot.joint_names)) for i in range(len(Y))]
        rows += commit_rows(tmp / "commit", data)
        rows += whole_process_rows(tmp, doc, robot)
    return rows


def commit_rows(base: Path, data: list[bytes], repeat: int = 5) -> list[dict]:
    """Moving 40 newly written hole CSVs into a directory that holds the same names (a generate run again):
    file by file, each renamed over its old copy, against one exchange of the two directories (io/atomic.py).
    Each round writes the staged files afresh; the move and the removal of what is left are timed (median of
    ``repeat``)."""
    from dmpctl.io.atomic import _move_files, _swap_in

    def once(move) -> float:
        out, stage = base / "out", base / "stage"
        stage.mkdir(parents=True)
        for i, b in enumerate(data):
            (stage / f"hole_{i}.csv").write_bytes(b)
        t0 = time.perf_counter()
        moved = move(stage, out)
        shutil.rmtree(stage, ignore_errors=True)  # as staged_dir does (after an exchange: the old directory)
        sec = time.perf_counter() - t0
        if moved is False:
            raise RuntimeError("the exchange is not available here")
        return sec

    rows = []
    for name, move in (("file by file (rename over each old file)", _move_files),
                       ("one exchange of the directories (renameat2)", _swap_in)):  # fmt: skip
        once(_move_files)  # the directory to rewrite, holding the same 40 names
        try:
            secs = sorted(once(move) for _ in range(repeat))
        except RuntimeError as exc:
            rows.append({"name": f"move 40 rewritten hole CSVs in, {name}", "value": "–", "unit": "s",
                         "note": str(exc)})  # fmt: skip
            continue
        rows.append({"name": f"move 40 rewritten hole CSVs in, {name}", "value": secs[len(secs) // 2],
                     "unit": "s", "note": f"median of {repeat}; {sum(map(len, data)) / 1e6:.0f} MB"})  # fmt: skip
        shutil.rmtree(base, ignore_errors=True)
    return rows


def writer_rows(t: np.ndarray, Y: np.ndarray, Yd: np.ndarray, names: list[str]) -> list[dict]:
    """The same 40 CSVs by the other writers measured for io/tables.py (those that are installed)."""
    cols = ["t", *names, *[f"{n}_vel" for n in names]]
    tables = [np.column_stack([t, Y[i], Yd[i]]) for i in range(len(Y))]

    def pandas(a):
        import pandas as pd

        return pd.DataFrame(a, columns=cols).to_csv(index=False, lineterminator="\n")

    def pandas12(a):
        import pandas as pd

        return pd.DataFrame(a, columns=cols).to_csv(index=False, float_format="%.12g", lineterminator="\n")

    def repr_join(a):
        return ",".join(cols) + "\n" + "\n".join(",".join(map(repr, row)) for row in a.tolist()) + "\n"

    def pyarrow(a):
        import io

        import pyarrow as pa
        import pyarrow.csv as pacsv

        buf = io.BytesIO()
        pacsv.write_csv(pa.table({c: a[:, j] for j, c in enumerate(cols)}), buf)
        return buf.getvalue()

    def polars(a):
        import polars as pl

        return pl.DataFrame({c: a[:, j] for j, c in enumerate(cols)}).write_csv()

    rows = []
    for name, fn, module in (("pandas to_csv, %.12g (the old writer, not round-trip exact)", pandas12, "pandas"),
                             ("pandas to_csv, repr", pandas, "pandas"), ("Python repr, joined", repr_join, None),
                             ("pyarrow.csv", pyarrow, "pyarrow"), ("polars", polars, "polars")):  # fmt: skip
        if module is not None:
            try:
                __import__(module)
            except ImportError:
                rows.append(
                    {
                        "name": f"write 40 hole CSVs, {name}",
                        "value": "–",
                        "unit": "s",
                        "note": "not installed",
                    }
                )
                continue
        sec = best_of(lambda fn=fn: [fn(a) for a in tables])
        rows.append({"name": f"write 40 hole CSVs, {name}", "value": sec, "unit": "s", "note": "same tables"})
    return rows


#: Runs one command and prints its wall time, peak RSS and CPU time: a small parent, so that the child's peak
#: memory is its own (a child forked from this benchmark would count this process's pages until its exec).
_RUN_ONE = (
    "import resource, subprocess, sys, time\n"
    "t0 = time.perf_counter(); rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode\n"
    "r = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
    "print(time.perf_counter() - t0, r.ru_maxrss, rc, r.ru_utime + r.ru_stime)"
)
#: The environment of a user's shell: Python writes and reuses bytecode (a session that sets
#: PYTHONDONTWRITEBYTECODE would compile dmpctl's sources in every run, 0.05-0.15 s).
_USER_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def timed(
    args: list[str], repeat: int = 3, env: dict[str, str] | None = None
) -> tuple[float, float, float, tuple[float, float]]:
    """Best wall time [s] of a whole process after one warm-up run, its peak resident memory [MB], best CPU
    time (user + system) [s], and the range of the 1-minute load average over the runs (the machine is shared:
    wall times scale with it, CPU times much less)."""
    best, peak, cpu, loads = float("inf"), 0.0, float("inf"), []
    for k in range(repeat + 1):
        out = subprocess.run(
            [sys.executable, "-c", _RUN_ONE, *args],
            capture_output=True,
            text=True,
            env={**_USER_ENV, **(env or {})},
        )
        wall, rss_kb, rc, cpu_s = out.stdout.split()
        if int(rc) != 0:
            raise RuntimeError(f"{' '.join(map(str, args))} failed: {out.stderr[-500:]}")
        loads.append(os.getloadavg()[0])
        if k > 0:  # the first run writes the bytecode caches and warms the file cache
            best, peak, cpu = min(best, float(wall)), max(peak, int(rss_kb) / 1024), min(cpu, float(cpu_s))
    return best, peak, cpu, (min(loads), max(loads))


#: Runs a dmpctl command in-process as its console script does and writes the modules it loaded, in the order
#: they were imported (to time those imports alone: what share of a command is importing).
_MODULES_OF = (
    "import json, sys\n"
    "out = sys.argv[1]; sys.argv = ['dmpctl', *sys.argv[2:]]\n"
    "from dmpctl.cli import main\n"
    "try:\n    main()\nexcept SystemExit:\n    pass\n"
    "open(out, 'w').write(json.dumps([m for m in sys.modules if all(p.isidentifier() for p in m.split('.'))]))\n"
)


def import_script(args: list, path: Path) -> Path:
    """A script that imports, in order, what the dmpctl command ``args`` imports (and does nothing else)."""
    modules = path.with_suffix(".json")
    subprocess.run([sys.executable, "-c", _MODULES_OF, modules, *map(str, args)], capture_output=True,
                   env=_USER_ENV, check=True)  # fmt: skip
    lines = [f"try:\n    import {m}\nexcept Exception:\n    pass" for m in json.loads(modules.read_text())]
    path.write_text("\n".join(lines) + "\n")
    return path


def whole_process_rows(tmp: Path, doc, robot) -> list[dict]:
    from dmpctl.robot.ik import ik_batch

    d = tmp / "cli"
    rows = []

    cpu_of = {}

    def row(
        name: str, args: list, note: str = "", repeat: int = 3, env: dict[str, str] | None = None
    ) -> float:
        sec, mb, cpu, (lo, hi) = timed([str(a) for a in args], repeat, env)
        rows.append({"name": f"whole process: {name}", "value": sec, "unit": "s",
                     "note": f"cpu {cpu:.3f} s; load {lo:.1f}-{hi:.1f}; peak {mb:.0f} MB{note}"})  # fmt: skip
        cpu_of[name] = cpu
        return sec

    row("dmpctl --help", [DMPCTL, "--help"])
    # the floor of every command: the interpreter and what the commands import (generate: numpy, click, rich,
    # orjson, jsonschema-rs; convert and fit also pandas, scipy.interpolate, Pinocchio)
    for what in ("pass", "import numpy", "import numpy, pinocchio", "import jsonschema", "import jsonschema_rs",
                 "import dmpctl.cli", "import dmpctl.cli, dmpctl.stages.generate", "import scipy.linalg",
                 "import scipy.interpolate", "import pandas"):  # fmt: skip
        row(f"python -c '{what}'", [sys.executable, "-c", what])

    def with_imports(name: str, args: list) -> float:
        """The command's row, then the row of its imports alone (the share of it that is importing)."""
        sec = row(name, args)
        script = import_script(args[1:], d / f"imports_{args[1]}.py")
        imp = row(f"imports alone of {name}", [sys.executable, script])
        rows[-1]["note"] += f"; {imp / sec:.0%} of the command"
        return sec

    with_imports("dmpctl convert, 8 fixture demos", [DMPCTL, "convert", *DEMOS, "--out", d / "task"])
    tasks = sorted((d / "task").glob("*.csv"))
    with_imports(
        "dmpctl fit --no-plots, 8 demos", [DMPCTL, "fit", *tasks, "--out", d / "model.json", "--no-plots"]
    )
    row("dmpctl fit (with figures), 8 demos", [DMPCTL, "fit", *tasks, "--out", d / "model_fig.json"])
    model = d / "model.json"
    gen40 = "dmpctl generate --no-plots, 40 holes"
    ours = with_imports(gen40, [DMPCTL, "generate", model, "--out", d / "g40", "--no-plots"])
    # stderr is a pipe in these rows, so the summary is plain text; on a terminal rich draws it (FORCE_COLOR
    # asks rich to draw into the pipe all the same: its imports and rendering, as a person at a terminal sees)
    gen40_rich = "dmpctl generate --no-plots, 40 holes, summary drawn by rich (as on a terminal)"
    drawn = row(
        gen40_rich, [DMPCTL, "generate", model, "--out", d / "g40", "--no-plots"], env={"FORCE_COLOR": "1"}
    )
    row("dmpctl generate (with figure), 40 holes", [DMPCTL, "generate", model, "--out", d / "g40f"])
    # the same 40 goals for the movement_primitives script: dmpctl's IK (it has none), its demonstration
    from dmpctl.models.file import load_model
    from dmpctl.stages.holes import hole_grid

    m = load_model(model)
    from dmpctl.dmp import rollout

    eq = rollout(m.joint, n_steps=int(round(m.joint.tau / m.joint.dt)))
    G, ok = ik_batch(robot, hole_grid(m.taught.hole).positions, m.goal_rotation(), m.taught.q_goal)
    np.savez(d / "mp_input.npz", t=eq.t, demo=eq.y, goals=G[ok], names=np.array(robot.joint_names))
    mp40 = "movement_primitives 0.9.1 + pandas script, 40 holes"
    theirs = row(mp40, [sys.executable, ROOT / "bench" / "mp_generate.py", d / "mp_input.npz", d / "mp40"],
                 "; configure + open_loop + to_csv per hole, IK given")  # fmt: skip
    rows.append({"name": "whole process: speed-up of dmpctl generate, 40 holes", "value": theirs / ours, "unit": "×",
                 "note": f"target ≥ 10×; wall times of '{gen40}' and of the script; CPU times "
                         f"{cpu_of[mp40] / cpu_of[gen40]:.1f}×; drawn by rich {theirs / drawn:.1f}× "
                         f"(CPU {cpu_of[mp40] / cpu_of[gen40_rich]:.1f}×)"})  # fmt: skip
    for per, fmt in ((200, "csv"), (200, "npz"), (1000, "npz")):
        out = d / f"g{per}{fmt}"
        sec = row(f"dmpctl generate --no-plots --format {fmt}, {5 * per} holes",
                  [DMPCTL, "generate", model, "--out", out, "--per-circle", per, "--format", fmt, "--no-plots"],
                  repeat=1 if per > 200 else 3)  # fmt: skip
        size = sum(f.stat().st_size for f in out.iterdir()) / 1e6
        rows[-1]["note"] += f"; {size:.0f} MB written; {sec / (5 * per) * 1e3:.2f} ms per hole"
    return rows


if __name__ == "__main__":
    for r in run():
        print(r)
