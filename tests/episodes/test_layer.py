"""The episode layer on a scripted cell: what runs in which order, what is never sent, what is kept.

The cell and its driver are fakes that record every call (the driver follows each command exactly), so the
order of start / judge / keep / finish and the commands sent are observed, not inferred from the layer's code.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from dmpctl.control.loop import Safety
from dmpctl.control.plan import JointTrajectory, Plan
from dmpctl.control.strategies.positional import Positional
from dmpctl.drivers.base import DriverState
from dmpctl.episodes.layer import Job, Strategies, Verdict, run_episodes, summary_row
from dmpctl.episodes.sink import write_episode
from dmpctl.errors import DataError
from dmpctl.io.execlog import read_execlog
from dmpctl.robot.model import RobotModel
from dmpctl.sim.scene import Q_REF

DT = 0.01
CRITERIA = {"min_depth_m": 0.011, "max_lateral_m": None, "demonstrated_depth_m": 0.02}


class EchoDriver:
    """Follows every command exactly; no force sensor."""

    dt = DT
    has_wrench = False

    def __init__(self) -> None:
        self.q, self.t, self.sent = np.asarray(Q_REF, dtype=float), 0.0, 0

    def read(self) -> DriverState:
        return DriverState(self.t, self.q.copy(), None, self.t)

    def servo(self, q: np.ndarray, qd: np.ndarray) -> None:
        self.q, self.t, self.sent = np.asarray(q, dtype=float).copy(), self.t + DT, self.sent + 1

    def stop(self) -> None:
        pass

    def close(self) -> None:
        pass


class ScriptedCell:
    """Records every step; judges success by where the plan ended (the driver's last joints)."""

    def __init__(self, events: list) -> None:
        self.robot = RobotModel.load()
        self.safety = Safety(freeze_samples=0)
        self.events = events
        self._driver = EchoDriver()

    @property
    def driver(self) -> EchoDriver:
        return self._driver

    def start(self, job: Job, iteration: int) -> None:
        self.events.append(("start", job.hole_id, iteration))
        self._driver.q = job.plan.trajectory.q[0].copy()
        self._end = job.plan.trajectory.q[-1]

    def observe(self, state: DriverState) -> tuple[float, float, float]:
        return 0.0, 0.0, 0.0

    def judge(self, log) -> Verdict:
        self.events.append(("judge", log.outcome))
        ok = bool(np.abs(self._driver.q - self._end).max() < 1e-9)
        return Verdict(ok, "success" if ok else "missed", "scripted", 0.02, 0.0, CRITERIA)

    def refuse(self, job: Job, detail: str) -> Verdict:
        self.events.append(("refuse", job.hole_id, self._driver.sent))
        return Verdict(False, "refused", detail, 0.0, 0.0, CRITERIA)

    def finish(self, log) -> None:
        self.events.append(("finish", log.outcome))


def _job(hole_id: int, jump_rad: float = 0.0) -> Job:
    """A 1 s move of 0.1 rad on the first joint (a jump of ``jump_rad`` at mid-way breaks the speed limit)."""
    t = DT * np.arange(101)
    Q = np.tile(np.asarray(Q_REF, dtype=float), (len(t), 1))
    Q[:, 0] += 0.1 * (3 * (t / t[-1]) ** 2 - 2 * (t / t[-1]) ** 3)
    Q[50:, 0] += jump_rad
    Qd = np.gradient(Q, t, axis=0)
    plan = Plan(hole_id, JointTrajectory(t, Q, Qd), None, f"hole_{hole_id}.csv")
    return Job(hole_id, 30.0, 0.0, 0.0, -0.45, 0.03, "positional", plan.source, (0.0, -0.45, 0.05), plan)


@pytest.fixture
def run():
    events: list = []
    cell = ScriptedCell(events)
    kept = []

    def sink(ep):
        events.append(("keep", ep.job.hole_id, ep.record.reason))
        kept.append(ep)

    jobs = [_job(1), _job(2, jump_rad=0.5), _job(3)]
    run_episodes(jobs, cell, Strategies({}), sink)
    return events, kept, cell


def test_a_refused_plan_is_kept_before_anything_moves_and_never_sent(run):
    events, kept, cell = run
    # the refused hole first, with nothing sent yet; then each runnable hole: start, judge, keep, finish
    assert events[:2] == [("refuse", 2, 0), ("keep", 2, "refused")]
    assert events[2:] == [
        ("start", 1, 1), ("judge", "completed"), ("keep", 1, "success"), ("finish", "completed"),
        ("start", 3, 1), ("judge", "completed"), ("keep", 3, "success"), ("finish", "completed"),
    ]  # fmt: skip
    refused = kept[0]
    assert refused.table is None and refused.record.outcome == "refused" and refused.record.ticks == 0
    assert "speed" in refused.record.verdict.detail
    # every command went to holes 1 and 3: one per tick of their logs
    assert cell.driver.sent == sum(ep.record.ticks for ep in kept)


def test_summary_row_and_log_round_trip_through_the_execlog_reader(run, tmp_path):
    _, kept, _ = run
    for ep in kept:
        path = write_episode(tmp_path, ep, {"driver": "fake"}, {"tool": "test"})
        log = read_execlog(path)
        row = summary_row(ep)
        assert (log.strategy, log.hole.hole_id, log.iteration) == ("positional", ep.job.hole_id, 1)
        assert (log.success, log.reason) == (row["success"], row["reason"])
        assert log.final_depth_m * 1000.0 == row["depth_mm"] and log.peak_force_n == row["peak_force_n"]
        assert (log.tick_log is None) == (ep.table is None)
        if ep.table is not None:  # the tick log holds every tick, its columns as the table's
            ticks = log.ticks()
            assert len(ticks) == ep.record.ticks
            np.testing.assert_allclose(ticks.to_numpy(), ep.table, rtol=1e-8, atol=1e-12)


def test_a_bad_log_is_one_line_naming_the_file(run, tmp_path):
    _, kept, _ = run
    path = write_episode(tmp_path, kept[1], {}, {"tool": "test"})
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "reason": "missed"}))  # success true but a failure's reason
    with pytest.raises(DataError) as info:
        read_execlog(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and "reason" in msg


class _Learner(Positional):
    """An iterative strategy for the layer's test: position control that 'learns' nothing but counts."""

    def __init__(self) -> None:
        super().__init__()
        self.lessons = 0

    def learn(self, log, success: bool) -> dict:
        self.lessons += 1
        return {"error_mm": 0.0, "learned": bool(success)}

    def learned(self) -> JointTrajectory:
        return self.traj


class _IterativeStrategies(Strategies):
    def attempts(self, name: str) -> int:
        return 3

    def iterative(self, name: str) -> bool:
        return True

    def make(self, name: str):
        return _Learner()


class _FailingCell(ScriptedCell):
    def judge(self, log) -> Verdict:
        super().judge(log)
        return Verdict(False, "missed", "scripted miss", 0.0, 0.003, CRITERIA)


def test_an_iterative_strategy_hands_on_a_learned_trajectory_only_if_an_attempt_succeeded():
    """Nothing is learned from failed attempts (ILC keeps its term), so a hole whose every attempt failed has
    no learned trajectory to replay (before, its unlearned plan was written as 'learned')."""
    for cell, expect in ((ScriptedCell([]), True), (_FailingCell([]), False)):
        kept = []
        run_episodes([_job(1)], cell, _IterativeStrategies({}), kept.append)
        assert [ep.record.iteration for ep in kept] == [1, 2, 3]
        assert all(ep.learned is None for ep in kept[:2])
        assert (kept[-1].learned is not None) is expect
