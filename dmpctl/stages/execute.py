"""Execute stage (simulation): every generated trajectory, at its hole, with each strategy, in MuJoCo.

The thesis's evaluation (ch. 4): the learned movement is generalised to holes around the taught one and
executed with each strategy of :mod:`dmpctl.control.strategies` (position control, hybrid position/force
control, the lecture's search, ILC over repeated attempts). Here each hole × strategy (× iteration) is one
*episode* of the simulated UR5 (:class:`dmpctl.drivers.sim.SimDriver`), run by the one executor
:func:`dmpctl.control.loop.execute`.

Where the hole really is. The demonstrations were made at the simulated taught hole, whose true rim is
``scenario.TAUGHT_HOLE_TOP`` plus the robot's hole-estimate error there (what ``record --sim`` writes as
``hole_true``), and ``generate`` placed hole k at the *learned* taught goal + Δ_k (``holes.csv``). So the
physical hole k is the true taught hole + Δ_k, and the simulated block is put there plus hole k's own
estimate error (the driver adds it): every hole is off by exactly that error relative to the taught one
(:func:`plan_jobs`). The arm itself carries the calibration error, so a trajectory planned with the nominal
model ends off the hole by an amount that grows with the distance from the taught hole (as in the thesis). What only the simulation knows reaches the
log and the classification through one object, :class:`GroundTruth` (the true rim, the true peg tip), never
through the driver interface.

Success (from contact physics only; the sim's truths at the end of the episode, judged against the true
hole by :func:`dmpctl.sim.insertion.judge`, never against a planned depth):

* inside the hole: the tip within 0.95 mm of the true hole's axis (the 0.9 mm radial clearance, plus 0.05 mm
  for the 24-sided polygon of the simulated hole); for the square peg within 0.62 mm (a corner of its
  bore: √2 × the 0.4 mm clearance per side, :mod:`dmpctl.pegs`);
* engaged: the tip at least 11 mm below the true rim — past the 1 mm chamfer by one peg diameter (10 mm);
  a peg held up on the surface or the chamfer ends within 1 mm of the rim. Whether it also rests on the
  bottom of the blind hole (30 mm, where the teacher seated it) is recorded as ``seated``;
* the run completed: no protective stop of the robot and no stop by the loop's safety checks.

Failure reasons (``reason``): a stop class of the loop (``force_limit``, ``protective_stop``,
``joint_*_limit``, ``start_pose``, ``timeout``, ``search_timeout``, ``sensor_dropout``, ``sensor_freeze``,
``servo_timeout``), ``refused`` (the trajectory failed the limit check before anything was sent), else
``missed`` (the tip ended outside the hole) or ``shallow`` (inside, not deep enough).

Faults (``inject``): a fault of :data:`dmpctl.drivers.sim.FAULTS` at a chosen time of the chosen holes'
episodes; the executor stops the robot, the episode's log up to the fault is written with the fault as its
reason, and the next episode starts from a reset cell.

Iterative strategies (ILC): ``iterations`` episodes per hole in one worker, the strategy learning between
them; one log per iteration (``hole_<id>_it<j>``), and the learned trajectories written as a generate
directory ``OUT/<strategy>/learned/`` (manifest, trajectories, force profile) that ``execute --strategy
positional`` replays.

Outputs (written atomically, one pair per episode, so an interrupted run leaves only complete episodes):
``OUT/<strategy>/hole_<id>.csv`` (the tick log, columns :data:`LOG_COLUMNS`) and ``OUT/<strategy>/hole_<id>.json``
(``schemas/execlog.schema.json``: outcome, reason, hole, metrics, settings, provenance).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, is_dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from dmpctl import scenario
from dmpctl.control import strategies as registry
from dmpctl.control.loop import DEFAULT_FREEZE_SAMPLES, ExecutionLog, Safety, execute
from dmpctl.control.plan import ForceProfile, JointTrajectory, Plan
from dmpctl.errors import DataError, DmpctlError
from dmpctl.io import generated
from dmpctl.io.atomic import atomic_write_text
from dmpctl.io.provenance import command_line, make_provenance
from dmpctl.io.runplan import write_run_plan
from dmpctl.io.schema import validate_document
from dmpctl.parallel import run_pool
from dmpctl.pegs import DEFAULT_PEG, check_peg
from dmpctl.sim import insertion
from dmpctl.sim.errors import SimErrors

#: Force limit of the loop's guard in the simulation [N] (see dmpctl.control.loop).
SIM_FORCE_LIMIT_N = 60.0
#: Attempts per hole of an iterative strategy (ILC) unless told.
DEFAULT_ITERATIONS = 5

REASON_SUCCESS = "success"
REASON_MISSED = "missed"
REASON_SHALLOW = "shallow"
REASON_REFUSED = "refused"

_J = scenario.UR_JOINTS
#: Columns of the per-episode log CSV, in order (``phase``: index into ``dmpctl.control.loop.PHASES``).
LOG_COLUMNS: tuple[str, ...] = (
    "t", "s", "rate", "phase", "iteration", *(f"q_cmd_{j}" for j in _J), *(f"q_meas_{j}" for j in _J),
    "fx", "fy", "fz", "tx", "ty", "tz", "depth_m", "lateral_m", "hole_dx_m", "hole_dy_m",
    "offset_x", "offset_y", "offset_z",
)  # fmt: skip

Progress = Any  # rich.progress.Progress or anything with add_task/advance


@dataclass(frozen=True)
class Job:
    """One episode to run: a hole, its trajectory file and a strategy."""

    hole_id: int
    radius_mm: float
    angle_deg: float
    x: float
    y: float
    z: float
    strategy: str
    traj_path: str
    rim_nominal: tuple[float, float, float]
    #: the hole turned about the vertical [deg] (manifest ``yaw_deg``; 0: the taught orientation)
    yaw_deg: float = 0.0


class Injection(NamedTuple):
    """A fault to inject: ``kind`` (:data:`dmpctl.drivers.sim.FAULTS`) at ``at_s`` seconds of every episode of
    the holes ``holes`` (None: every hole)."""

    kind: str
    at_s: float
    holes: tuple[int, ...] | None = None

    def applies(self, hole_id: int) -> bool:
        return self.holes is None or hole_id in self.holes


@dataclass(frozen=True)
class Config:
    """What every worker needs besides the job (pickled once per worker)."""

    errors: SimErrors
    seed: int
    dt: float
    force_path: str | None
    settings: Mapping[str, Any]
    force_limit_n: float
    iterations: int = 1
    inject: tuple[Injection, ...] = ()
    peg: str = DEFAULT_PEG


@dataclass(frozen=True)
class GroundTruth:
    """The simulation's truth about one episode's hole, given to the log and to :func:`classify` explicitly.

    ``rim``: true rim centre of the hole [m], base frame (the hole's axis is vertical through it);
    ``tip``: the true peg tip now [m]. What counts as inserted is :mod:`dmpctl.sim.insertion`'s.
    """

    rim: np.ndarray
    tip: Callable[[], np.ndarray]

    def observe(self, state: object = None) -> tuple[float, float, float]:
        """(tip depth below the rim, tip − axis in x, in y) [m]: the executor's per-tick ``observe`` (the
        robot's reported state is not needed: the truth is the simulation's)."""
        p = self.tip()
        return float(self.rim[2] - p[2]), float(p[0] - self.rim[0]), float(p[1] - self.rim[1])

    def depth_and_lateral(self) -> tuple[float, float]:
        """(depth below the rim, distance from the axis) of the tip now [m]."""
        d, dx, dy = self.observe()
        return d, float(np.hypot(dx, dy))


# --------------------------------------------------------------------------------------------- inputs
def read_manifest(traj_dir: Path) -> dict[str, Any]:
    """``manifest.json`` of ``generate`` (:func:`dmpctl.io.generated.read_manifest`), plus what the simulated
    execution needs: the taught goal, to place the true holes relative to the taught one."""
    manifest = generated.read_manifest(traj_dir)
    if "taught_goal" not in manifest:
        raise DataError(
            traj_dir / "manifest.json",
            "taught_goal missing: needed to place the holes relative to the taught hole",
        )
    return manifest


def taught_hole_true(errors: SimErrors) -> np.ndarray:
    """True rim centre of the taught hole of the simulated cell [m], base frame.

    ``record --sim`` puts the block at ``TAUGHT_HOLE_TOP`` plus the robot's hole-estimate error there and
    records it as ``hole_true``; this is that same point for the robot ``errors`` (record and execute share
    the cell: ``--robot-seed`` on both), computed instead of read back because a generate directory does not
    lead back to the recording.
    """
    rim = np.asarray(scenario.TAUGHT_HOLE_TOP, dtype=float)
    return rim + errors.hole_offset(rim)


#: How far the trajectories' taught goal may lie from the simulated cell's taught hole [m]: the simulated robot's
#: calibration error moves a nominal reading by up to ~2 cm (18 mm over robots 0-9); further away the goal was
#: taught at another hole than the one the cell has.
MAX_CELL_OFFSET_M = 0.05


def check_taught_in_cell(traj_dir: Path, manifest: dict[str, Any], taught_rim: np.ndarray) -> None:
    """Refuse trajectories taught at a hole the simulated cell does not have (DataError naming the manifest).

    The cell's block stands at its own taught hole (``record --sim``); the grid is placed relative to it. A
    recording made elsewhere (another robot, another table) would otherwise run every episode in the air or
    into the block and report it as a plain miss.
    """
    goal = np.asarray(manifest["taught_goal"], dtype=float)
    rim = np.asarray(taught_rim, dtype=float)
    lateral = float(np.hypot(*(goal[:2] - rim[:2])))
    above = float(goal[2] - rim[2])  # the taught goal lies in the hole: 0 to HOLE_DEPTH below the rim
    if (
        lateral > MAX_CELL_OFFSET_M
        or not -scenario.HOLE_DEPTH - MAX_CELL_OFFSET_M <= above <= MAX_CELL_OFFSET_M
    ):
        raise DataError(
            traj_dir / "manifest.json",
            f"taught goal {np.round(goal, 3).tolist()} m is {lateral * 1000:.0f} mm beside and {above * 1000:+.0f} mm "
            f"above the simulated cell's taught hole (rim {np.round(rim, 3).tolist()} m): the sim can only execute "
            "demonstrations taught in its cell (dmpctl record --sim)",
        )


def plan_jobs(
    traj_dir: Path,
    manifest: dict[str, Any],
    strategies: Sequence[str],
    holes: Sequence[int] | None,
    taught_rim: np.ndarray | None = None,
) -> list[Job]:
    """The episodes: selected holes (all generated ones by default) × strategies, in manifest order.

    Hole k lies at ``taught_rim`` (the true taught hole, :func:`taught_hole_true`; default: the nominal
    ``TAUGHT_HOLE_TOP``) plus its offset from the learned taught goal in ``holes.csv``; the job's
    ``rim_nominal`` is that point, to which the driver adds hole k's own estimate error.
    """
    entries = {int(e["hole_id"]): e for e in generated.select_holes(traj_dir, manifest, holes)}
    ids = list(entries)
    goal = np.asarray(manifest["taught_goal"], dtype=float)
    taught = np.asarray(scenario.TAUGHT_HOLE_TOP if taught_rim is None else taught_rim, dtype=float)
    jobs = []
    for strategy in strategies:
        for h in ids:
            e = entries[h]
            file = traj_dir / e["file"]
            if not file.is_file():
                raise DataError(file, "trajectory file listed in manifest.json is missing")
            x, y = float(e.get("x", goal[0])), float(e.get("y", goal[1]))
            rim = taught + np.array([x - goal[0], y - goal[1], 0.0])
            jobs.append(
                Job(
                    h,
                    float(e.get("radius_mm", np.hypot(x - goal[0], y - goal[1]) * 1000)),
                    float(e.get("angle_deg", np.degrees(np.arctan2(y - goal[1], x - goal[0])) % 360)),
                    x,
                    y,
                    float(e.get("z", goal[2])),
                    strategy,
                    str(file),
                    tuple(float(v) for v in rim),
                    float(e.get("yaw_deg", 0.0)),
                )  # fmt: skip
            )
    return jobs


# --------------------------------------------------------------------------------------------- workers
_WORKER: dict[str, Any] = {}


def _init_worker(config: Config) -> None:
    """Build the simulator and the robot model once per process (spawn-safe: everything from the config)."""
    from dmpctl.drivers.sim import SimDriver
    from dmpctl.robot.model import RobotModel

    _WORKER.clear()
    _WORKER["config"] = config
    _WORKER["driver"] = SimDriver(config.errors, seed=config.seed, peg=config.peg)
    _WORKER["robot"] = RobotModel.load()
    force = None
    if config.force_path:
        path = Path(config.force_path)
        force = ForceProfile(*generated.read_force(path.parent, {"force_profile": path.name}))
    _WORKER["force"] = force


def classify(log: ExecutionLog, depth: float, lateral: float, peg: str | None = None) -> tuple[bool, str]:
    """(success, reason class) of an episode from the sim's truths at its end (see module docstring); ``peg``
    picks the hole's clearance (None: round)."""
    if log.protective_stop:
        return False, "protective_stop"
    if log.outcome != "completed":
        return False, log.stop
    verdict = insertion.judge(depth, lateral, peg)
    return verdict == insertion.INSERTED, REASON_SUCCESS if verdict == insertion.INSERTED else verdict


def _detail(
    reason: str, log: ExecutionLog | None, depth: float, lateral: float, peg: str | None = None
) -> str:
    where = f"tip {depth * 1000:.1f} mm deep, {lateral * 1000:.2f} mm off the hole axis"
    if reason == REASON_SUCCESS:
        seated = ", seated on the bottom" if insertion.seated(depth, lateral, peg) else ""
        return f"inserted: {where}{seated}"
    if reason == REASON_MISSED:
        return f"missed the hole: {where} (inside means <= {insertion.lateral_tol(peg) * 1000:.2f} mm)"
    if reason == REASON_SHALLOW:
        return f"not deep enough: {where} (needs >= {insertion.min_depth(peg) * 1000:.1f} mm)"
    return f"{log.reason if log is not None else reason}; {where}"


def _episode(job: Job, strategy: Any, iteration: int, injection: Injection | None) -> dict[str, Any]:
    """One episode of ``strategy`` at the job's hole in this process's simulator: log arrays and record."""
    from dmpctl.robot.limits import check_trajectory

    cfg: Config = _WORKER["config"]
    driver, robot = _WORKER["driver"], _WORKER["robot"]
    t, Q, Qd = read_job_trajectory(job, cfg.dt)
    plan = Plan(job.hole_id, JointTrajectory(t, Q, Qd), _WORKER["force"], job.traj_path)
    driver.reset(Q[0], np.asarray(job.rim_nominal), np.deg2rad(job.yaw_deg))
    if injection is not None:
        driver.inject(injection.kind, injection.at_s)
    truth = GroundTruth(driver.hole_rim_true(), driver.peg_tip_true)
    problems = check_trajectory(t, Q, Qd, robot)
    log: ExecutionLog | None = None
    if problems:
        reason, success = REASON_REFUSED, False
    else:
        log = execute(driver, plan, strategy, robot, _safety(cfg), truth.observe)
    depth, lateral = truth.depth_and_lateral()
    if log is not None:
        success, reason = classify(log, depth, lateral, cfg.peg)
    detail = "; ".join(problems[:3]) if problems else _detail(reason, log, depth, lateral, cfg.peg)
    record = {
        "peg": cfg.peg,
        "success": bool(success),
        "reason": reason,
        "detail": detail,
        "iteration": int(iteration),
        "outcome": log.outcome if log is not None else "refused",
        "stop": log.stop if log is not None else REASON_REFUSED,
        "protective_stop": bool(log.protective_stop) if log is not None else False,
        "final_depth_m": float(depth),
        "final_lateral_m": float(lateral),
        "seated": bool(success and insertion.seated(depth, lateral, cfg.peg)),
        "peak_force_n": log.peak_force if log is not None else 0.0,
        "true_hole_rim": [float(v) for v in truth.rim],
        "true_hole_yaw_deg": float(np.degrees(driver.hole_yaw_true())),
        "ticks": int(len(log.t)) if log is not None else 0,
        "duration_s": float(log.duration_s) if log is not None else 0.0,
        "sim_time_s": float(len(log.t) * driver.dt) if log is not None else 0.0,
        "wall_time_s": float(log.wall_s) if log is not None else 0.0,
        "compute_ms_per_tick": _compute_stats(log),
        "strategy_result": _jsonable(log.info) if log is not None else {},
        "injected": None if injection is None else {"kind": injection.kind, "at_s": injection.at_s},
    }
    table = _log_table(log, iteration) if log is not None else None
    return {"job": job, "record": record, "table": table, "log": log}


def read_job_trajectory(job: Job, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The job's trajectory (t from 0, Q, Qd) through the one reader of generate's output."""
    path = Path(job.traj_path)
    _, t, Q, Qd = generated.read_trajectory(path.parent, {"file": path.name, "hole_id": job.hole_id}, dt)
    return t, Q, Qd


def _safety(cfg: Config) -> Safety:
    # the freeze detector relies on a live sensor's noise: an ideal, noise-free simulated sensor repeats itself
    freeze = DEFAULT_FREEZE_SAMPLES if cfg.errors.force_noise_n > 0 else 0
    return Safety(force_limit_n=cfg.force_limit_n, freeze_samples=freeze)


def run_hole(job: Job) -> list[dict[str, Any]]:
    """Every episode of the job's hole and strategy (``iterations`` of them for an iterative strategy)."""
    cfg: Config = _WORKER["config"]
    module = registry.module(job.strategy)
    strategy = registry.make(job.strategy, cfg.settings)
    injection = next((i for i in cfg.inject if i.applies(job.hole_id)), None)
    runs = cfg.iterations if module.ITERATIVE else 1
    results = []
    for it in range(1, runs + 1):
        res = _episode(job, strategy, it, injection)
        results.append(res)
        if res["log"] is None:  # refused: nothing to learn from, nothing else to try
            break
        if module.ITERATIVE:
            update = strategy.learn(res["log"], res["record"]["success"])
            res["record"]["strategy_result"]["learning"] = _jsonable(update)
    if module.ITERATIVE and results[-1]["log"] is not None:
        results[-1]["learned"] = strategy.learned()
    for res in results:
        del res["log"]  # the arrays are in the table; the log object need not travel back
    return results


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.bool_ | bool):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating | float):
        return float(v) if np.isfinite(v) else None
    return v


def _compute_stats(log: ExecutionLog | None) -> dict[str, float]:
    if log is None or len(log.compute_s) == 0:
        return {"median": 0.0, "p99": 0.0, "max": 0.0}
    c = log.compute_s * 1000.0
    return {"median": float(np.median(c)), "p99": float(np.percentile(c, 99)), "max": float(c.max())}


def _log_table(log: ExecutionLog, iteration: int) -> np.ndarray:
    n = len(log.t)
    cols = [
        log.t[:, None], log.s[:, None], log.rate[:, None], log.phase[:, None], np.full((n, 1), iteration),
        log.q_cmd, log.q_meas, log.wrench, log.depth[:, None], log.lateral[:, None], log.hole_dxy, log.offset,
    ]  # fmt: skip
    return np.hstack(cols)


# --------------------------------------------------------------------------------------------- outputs
_INTEGER_COLUMNS = {LOG_COLUMNS.index("phase"), LOG_COLUMNS.index("iteration")}


def _csv_text(table: np.ndarray) -> str:
    lines = [",".join(LOG_COLUMNS)]
    fmt = [("{:.0f}" if j in _INTEGER_COLUMNS else "{:.9g}").format for j in range(len(LOG_COLUMNS))]
    lines += [",".join(f(v) for f, v in zip(fmt, row, strict=True)) for row in table]
    return "\n".join(lines) + "\n"


def episode_stem(hole_id: int, iteration: int, iterative: bool) -> str:
    """File stem of an episode's log: ``hole_<id>``, or ``hole_<id>_it<j>`` for an iterative strategy."""
    return f"hole_{hole_id}_it{iteration}" if iterative else f"hole_{hole_id}"


def write_episode(out_dir: Path, result: dict[str, Any], settings: dict[str, Any], provenance: dict) -> Path:
    """Write ``<strategy>/<stem>.csv`` then ``.json`` (the JSON last: its presence means complete)."""
    job: Job = result["job"]
    rec = result["record"]
    folder = out_dir / job.strategy
    stem = episode_stem(job.hole_id, rec["iteration"], registry.module(job.strategy).ITERATIVE)
    log_file = None
    if result["table"] is not None:
        log_file = f"{stem}.csv"
        atomic_write_text(folder / log_file, _csv_text(result["table"]))
    doc = {
        "format": "dmpctl.execlog",
        "version": 2,
        "strategy": job.strategy,
        "hole": {
            "hole_id": job.hole_id,
            "radius_mm": job.radius_mm,
            "angle_deg": job.angle_deg,
            "x": job.x,
            "y": job.y,
            "z": job.z,
            "yaw_deg": job.yaw_deg,
            "rim_nominal": list(job.rim_nominal),
        },  # fmt: skip
        "trajectory": job.traj_path,
        "log_file": log_file,
        **rec,
        "criteria": rec.get("criteria", insertion.criteria(rec.get("peg"))),  # a robot's are its own
        "settings": settings,
        "provenance": provenance,
    }
    path = folder / f"{stem}.json"
    validate_document(doc, "execlog", path)
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")
    return path


def write_learned(out_dir: Path, traj_dir: Path, manifest: dict[str, Any], learned: dict[int, Any]) -> Path:
    """The learned trajectories as a generate directory (manifest last), replayable by ``execute``."""
    from dmpctl.io.atomic import atomic_write_bytes

    out_dir.mkdir(parents=True, exist_ok=True)
    entries = []
    for e in manifest["trajectories"]:
        h = int(e["hole_id"])
        if h not in learned:
            continue
        traj: JointTrajectory = learned[h]
        name = f"hole_{h}.csv"
        atomic_write_bytes(out_dir / name, generated.hole_csv(traj.t, traj.q, traj.qd, list(_J)))
        entries.append({**e, "file": name, "samples": len(traj.t), "duration_s": float(traj.t[-1])})
    force = manifest.get("force_profile")
    if force:
        atomic_write_text(out_dir / force, (traj_dir / force).read_text(encoding="utf-8"))
    doc = {**manifest, "trajectories": entries, "refused": [], "unreachable": []}
    doc["provenance"] = {**manifest.get("provenance", {}), "learned_from": str(traj_dir / "manifest.json"),
                         "command": command_line()}  # fmt: skip
    path = out_dir / "manifest.json"
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")
    return path


def _summary_row(result: dict[str, Any]) -> dict[str, Any]:
    job, rec = result["job"], result["record"]
    return {
        "hole_id": job.hole_id,
        "radius_mm": job.radius_mm,
        "angle_deg": job.angle_deg,
        "yaw_deg": job.yaw_deg,
        "peg": rec.get("peg", DEFAULT_PEG),
        "strategy": job.strategy,
        "iteration": rec["iteration"],
        "success": rec["success"],
        "reason": rec["reason"],
        "depth_mm": rec["final_depth_m"] * 1000.0,
        "lateral_mm": rec["final_lateral_m"] * 1000.0,
        "peak_force_n": rec["peak_force_n"],
        "duration_s": rec["duration_s"],
    }


def _settings_doc(v: Any) -> Any:
    if is_dataclass(v) and not isinstance(v, type):
        return _settings_doc(v.as_dict() if hasattr(v, "as_dict") else asdict(v))
    if isinstance(v, Mapping):
        return {str(k): _settings_doc(x) for k, x in v.items()}
    return _jsonable(v)


# --------------------------------------------------------------------------------------------- the stage
def execute_sim(
    traj_dir: str | Path,
    out_dir: str | Path,
    strategy: str | Sequence[str] = "all",
    workers: int | None = None,
    errors: SimErrors | None = None,
    seed: int = 0,
    holes: Sequence[int] | None = None,
    progress: Progress | None = None,
    *,
    settings: Mapping[str, Any] | None = None,
    iterations: int = DEFAULT_ITERATIONS,
    inject: Sequence[Injection] = (),
    force_limit_n: float = SIM_FORCE_LIMIT_N,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    peg: str = DEFAULT_PEG,
) -> list[dict[str, Any]]:
    """Run every selected hole with the chosen strategies in the simulator; one summary row per episode.

    ``strategy``: a comma list or sequence of :func:`dmpctl.control.strategies.names` ("all" = every one).
    ``settings``: per-strategy settings (:func:`dmpctl.control.strategies.make`). ``errors``: the simulated
    robot's error sources (default: :class:`SimErrors` with its default magnitudes and ``seed``); ``seed``
    also seeds the sensor noise (the same stream at every reset, so an episode does not depend on which
    worker ran it or when). ``iterations``: attempts per hole of an iterative strategy. ``inject``: faults.
    ``peg``: the cell's peg and hole; trajectories generated for another peg are refused (DataError). The
    holes are turned by the manifest's ``yaw_deg``.
    ``workers``: processes (default: the number of cores; 1 runs in this process). Rows are in the order
    strategy, hole as in the manifest, iteration. Raises DataError for a bad manifest, trajectory or force
    file, ValueError for an unknown strategy or fault.
    """
    from dmpctl.drivers.sim import FAULTS, SimDriver

    traj_dir, out_dir = Path(traj_dir), Path(out_dir)
    chosen = registry.parse(strategy)
    if int(iterations) < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    for inj in inject:
        if inj.kind not in FAULTS:
            raise ValueError(f"unknown fault {inj.kind!r}; one of {', '.join(FAULTS)}")
    for name in chosen:
        if registry.module(name).NEEDS_WRENCH and not SimDriver.has_wrench:
            raise DmpctlError(f"strategy {name} needs a force sensor; the sim driver has none")
    for name in chosen:  # logs of an earlier run would be mixed into evaluate
        old = sorted((out_dir / name).glob("hole_*.json"))
        if old:
            raise DataError(out_dir / name, f"already holds {len(old)} execution log(s); use another --out")
    manifest = read_manifest(traj_dir)
    try:
        peg = check_peg(manifest.get("peg"), peg, "the manifest")
    except ValueError as exc:
        raise DataError(traj_dir / "manifest.json", str(exc)) from None
    errors = errors if errors is not None else SimErrors(seed=int(seed))
    check_taught_in_cell(traj_dir, manifest, taught_hole_true(errors))
    jobs = plan_jobs(traj_dir, manifest, chosen, holes, taught_hole_true(errors))
    dt = float(manifest["dt"])
    # validate every input before the first episode: a bad file fails fast, with its name
    for job in {(j.traj_path, j.hole_id): j for j in jobs}.values():
        read_job_trajectory(job, dt)
    force_path = None
    if any(registry.module(name).NEEDS_WRENCH for name in chosen):
        generated.read_force(traj_dir, manifest)
        force_path = str(traj_dir / manifest["force_profile"])
    strategy_settings = dict(settings or {})
    cfg = Config(errors, int(seed), dt, force_path, strategy_settings, float(force_limit_n), int(iterations),
                 tuple(inject), peg)  # fmt: skip
    settings_doc = {
        "errors": asdict(errors),
        "seed": int(seed),
        "force_limit_n": float(force_limit_n),
        "strategies": {name: _settings_doc(strategy_settings.get(name, {})) for name in chosen},
        "hybrid": _settings_doc(strategy_settings.get("hybrid", registry.module("hybrid").HybridSettings())),
        "iterations": int(iterations),
        "inject": [i._asdict() for i in inject],
        "taught_hole_true": [float(v) for v in taught_hole_true(errors)],
        "driver": "sim",
        "peg": peg,
    }
    mpath = traj_dir / "manifest.json"
    provenance = make_provenance(mpath)
    # the plan first: an interrupted run leaves complete episodes only, and evaluate knows what is missing
    write_run_plan(out_dir, [(j.strategy, j.hole_id) for j in jobs], provenance)
    n_workers = max(1, min(int(workers or os.cpu_count() or 1), len(jobs)))
    task = progress.add_task("execute (sim)", total=len(jobs)) if progress is not None else None
    results: dict[int, list[dict[str, Any]]] = {}

    def collect(i: int, hole_results: list[dict[str, Any]]) -> None:
        for result in hole_results:
            write_episode(out_dir, result, settings_doc, provenance)
            if on_result is not None:
                on_result(_summary_row(result))
        results[i] = hole_results
        if progress is not None:
            progress.advance(task)

    if n_workers == 1:
        _init_worker(cfg)
        try:
            for i, job in enumerate(jobs):
                collect(i, run_hole(job))
        finally:
            _WORKER.clear()
    else:  # spawned workers (one BLAS thread each); Ctrl-C stops them within seconds, keeping finished episodes
        run_pool(run_hole, jobs, collect, n_workers, initializer=_init_worker, initargs=(cfg,))
    ordered = [r for i in range(len(jobs)) for r in results[i]]
    for name in chosen:
        learned = {
            r["job"].hole_id: r["learned"] for r in ordered if r["job"].strategy == name and "learned" in r
        }
        if learned:
            write_learned(out_dir / name / "learned", traj_dir, manifest, learned)
    return [_summary_row(r) for r in ordered]
