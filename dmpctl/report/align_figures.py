"""The align strategy's phases (dmpctl.control.strategies.align): a figure of episodes and a table per phase.

* :func:`phase_table`: per phase of the align episodes (approach, search, max_insert, the three alignments,
  insert, settle) the median and largest time spent and the largest torque about the tool point, from the
  records the strategy keeps (``strategy_result``).
* :func:`plot_align_phases`: for a few episodes, over time from shortly before contact, the tip's depth, the
  contact force, the torque about the tool point (about the tool's z and y) and how far the tool has been
  turned about its z since contact — the phases as coloured bands.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.report.png import plt, save_figure

#: The order of the phases in tables and figures, with their colours.
PHASE_COLOURS = {
    "approach": "#f2f2f2", "search": "#fde0c5", "max_insert": "#d9ecd0", "align_local_z": "#cfe2f3",
    "align_global_z": "#b4cfe8", "align_local_y": "#d9d2e9", "insert": "#fff2cc", "settle": "#eeeeee",
}  # fmt: skip


def phase_table(docs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per phase the align episodes went through: episodes, median and largest seconds, largest
    torque about the tool point [N·m]."""
    rows = []
    mine = [d for d in docs if d.get("strategy") == "align" and d.get("strategy_result")]
    for phase in PHASE_COLOURS:
        times = [d["strategy_result"]["phase_time_s"][phase] for d in mine
                 if phase in d["strategy_result"].get("phase_time_s", {})]  # fmt: skip
        peaks = [d["strategy_result"]["phase_peak_torque_nm"][phase] for d in mine
                 if phase in d["strategy_result"].get("phase_peak_torque_nm", {})]  # fmt: skip
        if times:
            rows.append({"phase": phase, "episodes": len(times), "median_s": float(np.median(times)),
                         "max_s": float(np.max(times)), "peak_torque_nm": float(np.max(peaks))})  # fmt: skip
    return rows


def _tcp_series(df, robot) -> dict[str, np.ndarray]:
    from dmpctl import scenario
    from dmpctl.robot.sensor import shift_torque_point

    q_meas = df[[f"q_meas_{j}" for j in scenario.UR_JOINTS]].to_numpy()
    q_cmd = df[[f"q_cmd_{j}" for j in scenario.UR_JOINTS]].to_numpy()
    _, R = robot.fk_batch(q_meas)
    _, Rc = robot.fk_batch(q_cmd)
    lever = np.asarray(robot.tcp) - np.array([0.0, 0.0, scenario.FT_OFFSET_Z])
    W = df[["fx", "fy", "fz", "tx", "ty", "tz"]].to_numpy()
    tau = shift_torque_point(W, R @ lever)[:, 3:]  # about the TCP: lever from the sensor origin, base axes
    yaw = np.unwrap(np.arctan2(Rc[:, 1, 0], Rc[:, 0, 0]))
    return {
        "tz": np.einsum("ti,ti->t", tau, R[:, :, 2]),
        "ty": np.einsum("ti,ti->t", tau, R[:, :, 1]),
        "yaw_deg": np.degrees(yaw),
        "force": np.linalg.norm(W[:, :3], axis=1),
    }


def plot_align_phases(path: Path, episodes: Sequence[Mapping[str, Any]], robot) -> Path:
    """``episodes``: dicts with ``df`` (the tick log), ``label``, ``phases`` (:data:`dmpctl.control.loop.PHASES`
    names by code), ``title``; one column each."""
    ncol = max(1, len(episodes))
    fig, axes = plt.subplots(4, ncol, figsize=(6.2 * ncol, 9.0), sharex="col", squeeze=False)
    for c, e in enumerate(episodes):
        df, names = e["df"], e["phases"]
        s = _tcp_series(df, robot)
        t = df["t"].to_numpy()
        phase = df["phase"].to_numpy().astype(int)
        contact = np.flatnonzero(s["force"] > 2.0)
        t0 = max(0.0, t[contact[0]] - 0.5) if contact.size else 0.0
        keep = t >= t0
        i0 = int(np.argmax(keep))
        series = (
            (1000.0 * df["depth_m"].to_numpy(), "tip below the rim [mm]"),
            (s["force"], "|F| at the tool [N]"),
            (None, "torque at the tool point [N·m]"),
            (s["yaw_deg"] - s["yaw_deg"][i0], "tool turned about z [°]"),
        )
        for r, (y, label) in enumerate(series):
            ax = axes[r, c]
            # phase bands
            start = i0
            for k in range(i0 + 1, len(t) + 1):
                if k == len(t) or phase[k] != phase[start]:
                    name = names[phase[start]] if phase[start] < len(names) else str(phase[start])
                    ax.axvspan(t[start], t[min(k, len(t) - 1)], color=PHASE_COLOURS.get(name, "#ffffff"),
                               lw=0, zorder=0)  # fmt: skip
                    if r == 0 and t[min(k, len(t) - 1)] - t[start] > 0.4:
                        ax.text(0.5 * (t[start] + t[min(k, len(t) - 1)]), 1.02, name.replace("align_", ""),
                                transform=ax.get_xaxis_transform(), ha="center", fontsize=7, rotation=30)  # fmt: skip
                    start = k
            if y is None:
                ax.plot(t[keep], s["tz"][keep], lw=1.0, color="#1f77b4", label="about the tool's z")
                ax.plot(t[keep], s["ty"][keep], lw=1.0, color="#d62728", label="about the tool's y")
                ax.legend(fontsize=8, loc="upper right", frameon=False)
                top = np.percentile(np.abs(np.r_[s["tz"][keep], s["ty"][keep]]), 99.5)
                ax.set_ylim(-1.2 * top - 1e-3, 1.2 * top + 1e-3)
            else:
                ax.plot(t[keep], y[keep], lw=1.2, color="k")
            ax.set_ylabel(label, fontsize=9)
            ax.grid(alpha=0.3)
        axes[1, c].set_ylim(0, min(float(np.percentile(s["force"][keep], 99.5)) * 1.2, 80.0) + 1.0)
        axes[0, c].set_title(e["title"], fontsize=10, pad=28)
        axes[-1, c].set_xlabel("t [s]")
        axes[-1, c].set_xlim(t0, t[-1])
    fig.suptitle("align: search → maximum insertion → align about local z, global z, local y → insert", y=1.0)
    fig.tight_layout()
    return save_figure(fig, path)


def pick_episodes(docs: Sequence[Mapping[str, Any]], n: int = 2) -> list[Mapping[str, Any]]:
    """The align episodes worth drawing: the one that turned the peg furthest, then one that searched longest."""
    mine = [
        d for d in docs if d.get("strategy") == "align" and d.get("log_file") and d.get("strategy_result")
    ]
    turned = sorted(mine, key=lambda d: -abs(float(d["strategy_result"].get("turned_deg") or 0.0)))
    searched = sorted(
        mine, key=lambda d: -float(d["strategy_result"].get("phase_time_s", {}).get("search", 0.0))
    )
    picks: list[Mapping[str, Any]] = []
    for d in [*turned[:1], *searched[:1], *turned[1:]]:
        if d not in picks:
            picks.append(d)
        if len(picks) == n:
            break
    return picks
