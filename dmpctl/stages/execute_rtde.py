"""Execute generated trajectories on a real UR over RTDE, through the same loop and strategies as the simulation.

Per strategy and hole (the order of the simulation: strategy, then hole as in the manifest):

1. *Before connecting*, every trajectory passes the joint position, speed and acceleration limits
   (:func:`dmpctl.robot.limits.check_trajectory`); one that fails is logged as refused and never sent.
2. *The start*: the robot must stand within ``start_tol_rad`` of the trajectory's first waypoint — the
   executor's own start check (:func:`dmpctl.control.loop.execute`). ``approach=True``
   first moves there with a slow moveJ; a start inside the tolerance but more than 1 mrad away is closed
   with the same slow moveJ, so the first servo step is not a jump the loop's limits would refuse.
3. *The run*: the 100 Hz loop of :mod:`dmpctl.control.loop` with the chosen strategy, its force guard
   (``force_limit_n``, the loop's default), its per-tick limits and phase stopping; the RTDE driver
   (:class:`dmpctl.drivers.rtde.RTDEDriver`) streams each tick as servoJ at the controller rate.
4. *Back out*: straight up to the start's height (positional), then a slow moveJ to the start: the peg
   leaves the bore along its axis wherever the strategy found the hole.

Iterative strategies (ILC, ``iterations`` attempts per hole): the strategy object learns between attempts
(:meth:`~dmpctl.control.strategies.ilc.Ilc.learn`), and between attempts the robot returns to the start the
same way as after every hole (straight up, then moveJ). One log per attempt (``hole_<id>_it<j>``); when a
hole's attempts are done, its learned trajectory joins ``OUT/<strategy>/learned/``, a generate directory
that ``execute --strategy positional`` replays (as in the simulation).

Success. A robot knows where its tip is (forward kinematics of the measured joints), not where the hole is.
The hole's rim is estimated ``task_depth_m`` (``execute --insert-depth``; default
:data:`dmpctl.scenario.DEFAULT_TASK_DEPTH`) above the trajectory's goal — how far below the rim the
demonstrations ended — and the episode counts as inserted when it completed and the tip ended at least
:data:`dmpctl.sim.insertion.MIN_DEPTH_M` (11 mm: past the 1 mm chamfer by one peg diameter) below that
estimate: the simulation's depth criterion, against the estimated rim instead of the true one (a tip that far
below a rigid surface can only be in a hole). The offset from the planned axis is reported, not judged (a
search that found a displaced hole ends off the plan on purpose). The same estimate is the search's surface
height. A task shallower than 11 mm cannot be judged so and is refused.

Outputs: one execution log per hole × strategy (× attempt), the simulation's format
(``OUT/<strategy>/hole_<id>.csv`` and ``.json``), written when the episode is finished.

Anything that stops the robot ends the run with :class:`~dmpctl.drivers.rtde.RobotFault` (one line naming
the cause, exit 1; every stop path ran servoStop and stopScript): a stop of the loop (force limit, a limit,
a protective stop of the controller, a search that found nothing — that episode's log is written, it is a
result) or a fault of the driver (connection lost, stream stalled, script stopped — that episode has no
log). The logs of finished episodes stay; ``resume=True`` skips every hole × strategy whose (last) log
exists; a hole whose attempts were interrupted starts its learning again at attempt 1 (the learned term
lives in the strategy object, not in the logs). ``dry_run=True`` connects to nothing.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl import scenario
from dmpctl.control import strategies as registry
from dmpctl.control.loop import DEFAULT_FORCE_LIMIT_N, DEFAULT_START_TOL_RAD, ExecutionLog, Safety, execute
from dmpctl.control.plan import ForceProfile, JointTrajectory, Plan
from dmpctl.control.strategies.hybrid import HybridSettings
from dmpctl.control.strategies.positional import Positional
from dmpctl.control.strategies.search import SearchSettings
from dmpctl.drivers.base import DriverState
from dmpctl.drivers.rtde import ARRIVAL_TOL_RAD, RobotFault, RTDEDriver, one_line
from dmpctl.errors import DataError, DmpctlError
from dmpctl.io import generated
from dmpctl.io.provenance import make_provenance
from dmpctl.io.runplan import write_run_plan
from dmpctl.robot.limits import check_trajectory
from dmpctl.robot.model import RobotModel
from dmpctl.sim import insertion
from dmpctl.stages.execute import (
    DEFAULT_ITERATIONS,
    Job,
    _compute_stats,
    _detail,
    _jsonable,
    _log_table,
    classify,
    episode_stem,
    write_episode,
    write_learned,
)

#: Closer than this to the start [rad], the first servo step is taken as it is; farther, a slow moveJ closes it.
START_SNAP_RAD = ARRIVAL_TOL_RAD

Progress = Any


def _jobs(
    traj_dir: Path,
    manifest: dict,
    strategies: Sequence[str],
    holes: Sequence[int] | None,
    robot: RobotModel,
    task_depth_m: float,
):
    out = []
    for strategy in strategies:
        for e in generated.select_holes(traj_dir, manifest, holes):
            path = traj_dir / e["file"]
            if not path.is_file():
                raise DataError(path, "trajectory file listed in manifest.json is missing")
            _, t, Q, Qd = generated.read_trajectory(traj_dir, e, float(manifest["dt"]))
            traj = JointTrajectory(t, Q, Qd)
            goal = robot.fk(traj.q[-1])[0]  # the plan's own goal where the manifest gives no hole position
            x, y, z = (float(e.get(k, g)) for k, g in zip("xyz", goal, strict=True))
            rim = (x, y, z + float(task_depth_m))  # the rim estimate: the task's depth above the goal
            job = Job(int(e["hole_id"]), float(e.get("radius_mm", 0.0)), float(e.get("angle_deg", 0.0)), x, y, z,
                      strategy, str(path), rim)  # fmt: skip
            out.append((job, traj))
    return out


def robot_criteria(task_depth_m: float) -> dict[str, Any]:
    """The numbers a robot's log is judged by (the execution log's ``criteria``; module docstring)."""
    return {
        "min_depth_m": insertion.MIN_DEPTH_M, "max_lateral_m": None, "demonstrated_depth_m": float(task_depth_m),
        "rim": "estimated: the trajectory's goal height + the task's insertion depth (forward kinematics)",
    }  # fmt: skip


def _record(log: ExecutionLog, robot: RobotModel, rim: tuple[float, float, float], iteration: int,
            criteria: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    tip = robot.fk(log.q_meas[-1])[0] if len(log.t) else np.array(rim)
    depth = float(rim[2] - tip[2])
    lateral = float(np.hypot(tip[0] - rim[0], tip[1] - rim[1]))
    # the simulation's depth criterion against the estimated rim; inside is not judged (lateral 0: see the
    # module docstring)
    success, reason = classify(log, depth, 0.0)
    detail = _detail(reason, log, depth, lateral).replace("off the hole axis", "off the planned hole axis")
    return {
        "success": bool(success), "reason": reason,
        "detail": detail + " (forward kinematics against the estimated rim: no ground truth on a robot)",
        "outcome": log.outcome, "stop": log.stop, "protective_stop": bool(log.protective_stop),
        "final_depth_m": depth, "final_lateral_m": lateral, "peak_force_n": log.peak_force,
        "ticks": int(len(log.t)), "wall_time_s": float(log.wall_s), "compute_ms_per_tick": _compute_stats(log),
        "iteration": int(iteration), "duration_s": float(log.duration_s), "strategy_result": _jsonable(log.info),
        "criteria": criteria,
    }  # fmt: skip


def _estimate(robot: RobotModel, rim: tuple[float, float, float]) -> Any:
    """The executor's per-tick observe on a robot: the tip by forward kinematics against the planned rim."""
    rim_a = np.asarray(rim, dtype=float)

    def observe(state: DriverState) -> tuple[float, float, float]:
        tip = robot.fk(np.asarray(state.q, dtype=float))[0]
        return float(rim_a[2] - tip[2]), float(tip[0] - rim_a[0]), float(tip[1] - rim_a[1])

    return observe


def _refused_record(problems: list[str], criteria: dict[str, Any]) -> dict[str, Any]:
    return {
        "success": False, "reason": "refused", "detail": "; ".join(problems[:3]), "outcome": "refused",
        "stop": "refused", "protective_stop": False, "final_depth_m": 0.0, "final_lateral_m": 0.0,
        "peak_force_n": 0.0, "ticks": 0, "iteration": 1, "duration_s": 0.0, "criteria": criteria,
    }  # fmt: skip


def _row(job: Any, rec: dict[str, Any]) -> dict[str, Any]:
    return {
        "hole_id": job.hole_id, "strategy": job.strategy, "outcome": rec["outcome"], "success": rec["success"],
        "reason": rec["reason"], "depth_mm": rec["final_depth_m"] * 1000.0, "peak_force_n": rec["peak_force_n"],
    }  # fmt: skip


def _retract(
    driver: RTDEDriver, log: ExecutionLog, traj: JointTrajectory, robot: RobotModel, force_limit_n: float
) -> None:
    """Leave the hole straight up to the start's height (positional, force guarded), then moveJ to the start.

    Straight up, because a compliant or searching strategy ended wherever the hole was: replaying its path
    backwards would drag the peg sideways inside the bore. At the start's height the tool is clear of the
    block, so the joint move back to the start cannot touch it.
    """
    q_end = np.asarray(log.q_meas[-1], dtype=float)
    p_end, R_end = robot.fk(q_end)
    z_up = max(float(robot.fk(traj.q[0])[0][2]), float(p_end[2]) + 0.01)
    T = max(0.5, (z_up - p_end[2]) / 0.02)  # 20 mm/s
    t = np.arange(int(np.ceil(T / driver.dt)) + 1) * driver.dt
    s = np.minimum(t / T, 1.0)
    s = 3 * s**2 - 2 * s**3
    P = p_end + np.outer(s * (z_up - p_end[2]), [0.0, 0.0, 1.0])
    from dmpctl.robot.ik import ik_path

    Q = ik_path(robot, P, R_end, q_end)
    up = execute(
        driver, Plan(0, JointTrajectory(t, Q, np.gradient(Q, t, axis=0))), Positional(settle_s=0.2), robot,
        Safety(force_limit_n=force_limit_n, tare_ticks=1),
    )  # fmt: skip
    if up.outcome != "completed":
        raise RobotFault(f"leaving the hole stopped: {up.reason}")
    driver.move_to(traj.q[0])


def execute_rtde(
    traj_dir: str | Path,
    host: str | None,
    out_dir: str | Path | None,
    *,
    strategy: str = "positional",
    phase_stop: bool = False,
    force_limit_n: float = DEFAULT_FORCE_LIMIT_N,
    start_tol_rad: float = DEFAULT_START_TOL_RAD,
    approach: bool = False,
    dry_run: bool = False,
    resume: bool = False,
    holes: Sequence[int] | None = None,
    wrench: str = "rtde",
    hybrid: HybridSettings | None = None,
    search: SearchSettings | None = None,
    task_depth_m: float = scenario.DEFAULT_TASK_DEPTH,
    iterations: int = DEFAULT_ITERATIONS,
    progress: Progress | None = None,
    modules: tuple[Any, Any, Any] | None = None,
    log: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the selected holes with the chosen strategies on the UR at ``host``; one row per episode.

    ``task_depth_m``: how far below the rim the trajectories end (the rim estimate, the search's surface
    height, the depth criterion: module docstring). ``search``: the search's settings (its depth is
    ``task_depth_m``). ``iterations``: attempts per hole of an iterative strategy (ILC).
    """
    say = log or (lambda _m: None)
    traj_dir = Path(traj_dir)
    try:
        strategies = registry.parse(strategy)
    except ValueError as exc:
        raise DmpctlError(f"--strategy: {exc}") from None
    if force_limit_n <= 0:
        raise DmpctlError(f"force limit must be positive, got {force_limit_n:g} N")
    if int(iterations) < 1:
        raise DmpctlError(f"--iterations must be >= 1, got {iterations}")
    if not task_depth_m >= insertion.MIN_DEPTH_M:  # NaN too
        raise DmpctlError(
            f"--insert-depth {1000 * task_depth_m:g} mm: a robot's log counts a peg as inserted "
            f"{1000 * insertion.MIN_DEPTH_M:g} mm below the rim (past the chamfer by one peg diameter); "
            "a shallower task cannot be judged"
        )
    manifest = generated.read_manifest(traj_dir)
    robot = RobotModel.load()
    jobs = _jobs(traj_dir, manifest, strategies, holes, robot, task_depth_m)
    criteria = robot_criteria(task_depth_m)
    runs = {s: int(iterations) if registry.module(s).ITERATIVE else 1 for s in strategies}
    profile = None
    if any(registry.module(s).NEEDS_WRENCH for s in strategies):
        profile = (
            ForceProfile(*generated.read_force(traj_dir, manifest)) if manifest.get("force_profile") else None
        )
        if profile is None:
            say("hybrid: the manifest names no force profile: tracking zero force (pure compliance)")
    checks = {id(traj): check_trajectory(traj.t, traj.q, traj.qd, robot) for _, traj in jobs}

    if dry_run:
        rows = []
        for job, traj in jobs:
            problems = checks[id(traj)]
            status = "refused" if problems else "dry-run"
            say(
                f"hole {job.hole_id} ({job.strategy}): {status}: {traj.duration:.2f} s"
                + (f" x {runs[job.strategy]} attempts" if runs[job.strategy] > 1 else "")
                + (f"; {problems[0]}" if problems else "")
            )
            rows.append({"hole_id": job.hole_id, "strategy": job.strategy, "status": status,
                         "duration_s": traj.duration, "reason": "; ".join(problems)})  # fmt: skip
        return rows

    if host is None or out_dir is None:
        raise DmpctlError("executing on a robot needs --host and --out (or a dry run)")
    out_dir = Path(out_dir)

    def log_path(job: Any, it: int) -> Path:
        iterative = registry.module(job.strategy).ITERATIVE
        return out_dir / job.strategy / f"{episode_stem(job.hole_id, it, iterative)}.json"

    done = {(j.strategy, j.hole_id) for j, _ in jobs if log_path(j, runs[j.strategy]).is_file()}
    logged = [p for j, _ in jobs for it in range(1, runs[j.strategy] + 1) if (p := log_path(j, it)).is_file()]
    if logged and not resume:
        raise DataError(
            out_dir, f"already holds {len(logged)} execution log(s); use --resume or another --out"
        )
    search = replace(search or SearchSettings(), depth_m=float(task_depth_m))
    settings = {
        "driver": "rtde", "host": host, "strategy": strategy, "phase_stop": bool(phase_stop),
        "force_limit_n": float(force_limit_n), "start_tol_rad": float(start_tol_rad), "approach": bool(approach),
        "wrench": wrench, "hybrid": (hybrid or HybridSettings()).as_dict(), "insert_depth_m": float(task_depth_m),
        "search": _jsonable(search.as_dict()), "iterations": int(iterations),
    }  # fmt: skip
    mpath = traj_dir / "manifest.json"
    provenance = make_provenance(mpath)
    # the plan first (every selected episode, logged or not): evaluate then knows what an interruption left out
    write_run_plan(out_dir, [(j.strategy, j.hole_id) for j, _ in jobs], provenance)
    rows: list[dict[str, Any]] = []

    def keep(job: Any, rec: dict[str, Any], table: Any) -> None:
        write_episode(out_dir, {"job": job, "record": rec, "table": table}, settings, provenance)
        rows.append(_row(job, rec))

    pending = []
    for job, traj in jobs:
        if (job.strategy, job.hole_id) in done:
            say(f"hole {job.hole_id} ({job.strategy}): already logged, skipped (--resume)")
        elif checks[id(traj)]:
            keep(job, _refused_record(checks[id(traj)], criteria), None)
        else:
            partial = sum(log_path(job, it).is_file() for it in range(1, runs[job.strategy]))
            if partial:
                say(f"hole {job.hole_id} ({job.strategy}): {partial} of {runs[job.strategy]} attempts logged; "
                    "learning again from attempt 1 (the learned term is not kept between runs)")  # fmt: skip
            pending.append((job, traj))
    if not pending:
        return rows

    driver = _connect(host, wrench, robot, modules, say)
    settings["controller"] = driver.info.version if driver.info else "unknown"
    settings["controller_period_s"] = driver.period
    hybrid_settings = replace(hybrid or HybridSettings(), phase_stop=phase_stop)
    strategy_settings = {"hybrid": hybrid_settings, "search": search.with_(hybrid=hybrid_settings)}
    learned: dict[str, dict[int, JointTrajectory]] = {}
    total = sum(runs[j.strategy] for j, _ in pending)
    task = progress.add_task("execute (rtde)", total=total) if progress is not None else None
    current = ""  # the episode running, as messages name it
    try:
        for job, traj in pending:
            strategy_obj = registry.make(job.strategy, strategy_settings)
            n_runs = runs[job.strategy]
            for it in range(1, n_runs + 1):
                name = f"hole {job.hole_id} ({job.strategy}" + (
                    f", attempt {it}/{n_runs})" if n_runs > 1 else ")"
                )
                current = name
                _go_to_start(driver, traj, start_tol_rad, approach, say, name)
                safety = Safety(force_limit_n=force_limit_n, start_tol_rad=start_tol_rad)
                ex = execute(driver, Plan(job.hole_id, traj, profile, job.traj_path), strategy_obj, robot, safety,
                             _estimate(robot, job.rim_nominal))  # fmt: skip
                rec = _record(ex, robot, job.rim_nominal, it, criteria)
                if registry.module(job.strategy).ITERATIVE and ex.outcome == "completed":
                    rec["strategy_result"]["learning"] = _jsonable(strategy_obj.learn(ex, rec["success"]))
                keep(job, rec, _log_table(ex, it))
                if ex.outcome != "completed":
                    raise RobotFault(f"{name} stopped: {ex.reason}; robot stopped")
                _retract(driver, ex, traj, robot, force_limit_n)
                say(f"{name}: {rows[-1]['reason']}, peak force {ex.peak_force:.1f} N")
                current = ""
                if progress is not None:
                    progress.advance(task)
            if registry.module(job.strategy).ITERATIVE:
                folder = out_dir / job.strategy / "learned"
                learned.setdefault(job.strategy, _learned_so_far(folder))[job.hole_id] = (
                    strategy_obj.learned()
                )
                write_learned(folder, traj_dir, manifest, learned[job.strategy])
    except (RobotFault, RuntimeError) as exc:  # RuntimeError: ur_rtde lost the controller inside a call
        if not isinstance(exc, RobotFault):
            exc = RobotFault(f"lost the connection to the UR controller at {host}: {one_line(exc)}")
        driver.stop()
        where = "" if not current or str(exc).startswith("hole ") else f"{current}: "
        kept = f"; {len(rows)} log(s) kept in {out_dir} (execute --resume continues)" if rows else ""
        raise RobotFault(f"{where}{exc}{kept}") from None
    except KeyboardInterrupt:
        say("interrupted: stopping the robot (servoStop, stopScript)")
        driver.stop()
        raise
    finally:
        driver.close()
    return rows


def _learned_so_far(folder: Path) -> dict[int, JointTrajectory]:
    """The learned trajectories an earlier (resumed) run wrote to ``folder``, by hole id (none: empty)."""
    if not (folder / "manifest.json").is_file():
        return {}
    manifest = generated.read_manifest(folder)
    out = {}
    for e in manifest["trajectories"]:
        _, t, Q, Qd = generated.read_trajectory(folder, e, float(manifest["dt"]))
        out[int(e["hole_id"])] = JointTrajectory(t, Q, Qd)
    return out


def _connect(
    host: str, wrench: str, robot: RobotModel, modules: Any, say: Callable[[str], None]
) -> RTDEDriver:
    from dmpctl.drivers.wrench import FT300Wrench, parse_wrench_option

    kind, device = parse_wrench_option(wrench)
    source = None
    if kind == "ft300":
        from dmpctl.drivers.ft300 import FT300

        source = FT300Wrench(FT300(device), robot)
    try:
        return RTDEDriver(host, wrench=source, modules=modules, warn=say)
    except BaseException:
        if source is not None:
            source.close()
        raise


def _go_to_start(driver: RTDEDriver, traj: JointTrajectory, tol: float, approach: bool, say: Callable[[str], None],
                 name: str) -> None:  # fmt: skip
    """moveJ to the start when asked (--approach) or when a small gap would make the first step a jump."""
    q_now = driver.joint_positions()
    gap = float(np.abs(q_now - traj.q[0]).max())
    if (gap > tol and approach) or START_SNAP_RAD < gap <= tol:
        say(f"{name}: moving to the start ({gap:.3f} rad away) with moveJ")
        driver.move_to(traj.q[0])


def read_done(out_dir: Path) -> list[dict[str, Any]]:
    """The execution logs under ``out_dir`` (for tests and resume reports)."""
    return [json.loads(p.read_text()) for p in sorted(out_dir.glob("*/hole_*.json"))]
