"""Two studies side by side: ``dmpctl compare A B`` pairs the episodes of two sweeps (or two strategies of one).

A default is decided on paired outcomes: the same robot, teacher and hole run once with each alternative. The
pairs are the episodes both sweeps finished (the last attempt of an iterative strategy); each radius and the
pool get both success rates with Wilson intervals and McNemar's exact test on the discordant pairs, and each
robot the difference in successes — a default may win pooled and still lose on one robot, which is what a
claim over "several robots" has to show it does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dmpctl.errors import DataError
from dmpctl.stats import mcnemar, wilson_interval

Key = tuple[int, int, int]  # robot, teacher, hole


@dataclass(frozen=True)
class Side:
    """One alternative: a sweep directory, the strategy taken from it, and its settings (plan.json)."""

    out_dir: Path
    strategy: str
    settings: dict[str, Any]
    outcomes: dict[Key, tuple[float, bool]]  # (radius [mm], success) per robot, teacher, hole


def read_side(out_dir: str | Path, strategy: str) -> Side:
    """The last attempts of ``strategy`` in sweep ``out_dir`` (finished or still running: only finished lines)."""
    from dmpctl.stages.sweep import EPISODES_FILE, final_rows, read_episodes, read_plan

    out_dir = Path(out_dir)
    plan = read_plan(out_dir)
    if strategy not in plan.strategies:
        raise DataError(
            out_dir / "plan.json",
            f"strategy {strategy!r} is not in this sweep ({', '.join(plan.strategies)})",
        )
    done = read_episodes(out_dir / EPISODES_FILE, repair=False)
    rows = final_rows([r for doc in done.values() if doc["strategy"] == strategy for r in doc["rows"]])
    outcomes = {
        (r["robot_seed"], r["teacher_seed"], r["hole_id"]): (float(r["radius_mm"]), bool(r["success"]))
        for r in rows
    }
    return Side(out_dir, strategy, plan.settings.as_dict(), outcomes)


def _rates(k: int, n: int) -> dict[str, Any]:
    low, high = wilson_interval(k, n)
    return {"successes": k, "n": n, "ratio": k / n if n else 0.0, "wilson": [low, high]}


def _pairs(a: Side, b: Side, keys: Sequence[Key]) -> dict[str, Any]:
    test = mcnemar([a.outcomes[k][1] for k in keys], [b.outcomes[k][1] for k in keys])
    return {
        "a": _rates(test.both + test.only_a, test.pairs),
        "b": _rates(test.both + test.only_b, test.pairs),
        "only_a": test.only_a,
        "only_b": test.only_b,
        "p": test.p_value,
    }


def compare(a: Side, b: Side) -> dict[str, Any]:
    """Per radius, pooled and per robot: both rates (Wilson 95 %) and McNemar's exact p on the pairs both ran."""
    keys = sorted(set(a.outcomes) & set(b.outcomes))
    if not keys:
        raise DataError(
            b.out_dir, f"no episode of {b.strategy} pairs with one of {a.strategy} in {a.out_dir}"
        )
    radii = sorted({a.outcomes[k][0] for k in keys})
    robots = sorted({k[0] for k in keys})
    differs = {k: [a.settings.get(k), b.settings.get(k)] for k in sorted(set(a.settings) | set(b.settings))
               if a.settings.get(k) != b.settings.get(k)}  # fmt: skip
    return {
        "a": {"sweep": str(a.out_dir), "strategy": a.strategy},
        "b": {"sweep": str(b.out_dir), "strategy": b.strategy},
        "settings_differ": differs,
        "pairs": len(keys),
        "unpaired": {"a": len(a.outcomes) - len(keys), "b": len(b.outcomes) - len(keys)},
        "per_radius": [
            {"radius_mm": r, **_pairs(a, b, [k for k in keys if a.outcomes[k][0] == r])} for r in radii
        ],
        "pooled": _pairs(a, b, keys),
        "per_robot": [{"robot_seed": r, **_pairs(a, b, [k for k in keys if k[0] == r])} for r in robots],
    }
