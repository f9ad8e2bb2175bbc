"""Figures of a sweep: rates with their uncertainty, where the holes fail, why, and how cells differ.

* :func:`plot_rates_vs_radius` (from ``report/evaluation.py``, evaluate draws the same): success rate against
  radius per strategy with Wilson 95 % error bars;
* :func:`plot_hole_rates`: every hole of the grid coloured by its success rate over all robots and teachers,
  one panel per strategy (Fig. 4.8/4.9 for a study);
* :func:`plot_reasons`: failure reasons per strategy, stacked;
* :func:`plot_cells`: success rate per robot × teacher cell, one panel per strategy.

Each takes plain rows of the sweep summary and a path, writes the PNG atomically and returns the path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.report.evaluation import REASON_STYLE, STRATEGY_STYLE
from dmpctl.report.png import plt, save_figure


def plot_hole_rates(path: Path, holes: Sequence[Mapping[str, Any]], strategies: Sequence[str]) -> Path:
    """Every planned hole at its place around the taught hole [mm], coloured by success rate (k/n beside it)."""
    n = max(1, len(strategies))
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n + 1.0, 5.0), squeeze=False, layout="constrained")
    cmap = plt.get_cmap("RdYlGn")
    lim = 1.2 * max([float(h["radius_mm"]) for h in holes] + [10.0])
    scatter = None
    for ax, s in zip(axes[0], strategies, strict=True):
        mine = [h for h in holes if h["strategy"] == s and h["n"] > 0]
        a = np.deg2rad([float(h["angle_deg"]) for h in mine])
        r = np.array([float(h["radius_mm"]) for h in mine])
        rate = np.array([h["successes"] / h["n"] for h in mine])
        for rad in sorted(set(r.tolist())):
            ax.add_patch(plt.Circle((0, 0), rad, fill=False, ls=":", lw=0.7, color="0.6"))
        ax.plot(0, 0, marker="+", ms=14, mew=2, color="k", ls="none")
        scatter = ax.scatter(r * np.cos(a), r * np.sin(a), c=rate, cmap=cmap, vmin=0, vmax=1, s=140,
                             edgecolors="k", linewidths=0.6, zorder=3)  # fmt: skip
        for h, x, y in zip(mine, r * np.cos(a), r * np.sin(a), strict=True):
            ax.annotate(f"{h['successes']}/{h['n']}", (x, y), xytext=(0, 9), textcoords="offset points",
                        ha="center", fontsize=7)  # fmt: skip
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("x − taught hole [mm]")
        ax.set_ylabel("y − taught hole [mm]")
        ax.set_title(STRATEGY_STYLE.get(s, (None, None, s))[2])
        ax.grid(alpha=0.25)
    if scatter is not None:
        fig.colorbar(
            scatter, ax=list(axes[0]), fraction=0.03, pad=0.02, label="success rate over robots × teachers"
        )
    fig.suptitle("Where the holes succeed (+: the taught hole)")
    return save_figure(fig, path)


def plot_reasons(path: Path, reasons: Mapping[str, Mapping[str, int]], strategies: Sequence[str]) -> Path:
    """Outcome classes per strategy as stacked horizontal bars (counts of episodes)."""
    classes = sorted({c for s in strategies for c in reasons.get(s, {})}, key=lambda c: (c != "success", c))
    fig, ax = plt.subplots(figsize=(7.0, 0.8 + 0.7 * max(1, len(strategies))))
    left = np.zeros(len(strategies))
    for c in classes:
        counts = np.array([reasons.get(s, {}).get(c, 0) for s in strategies], dtype=float)
        color = REASON_STYLE.get(c, ("X", "#7f7f7f", c))[1]
        label = REASON_STYLE.get(c, ("X", "#7f7f7f", c))[2]
        ax.barh(
            range(len(strategies)),
            counts,
            left=left,
            color=color,
            edgecolor="k",
            lw=0.5,
            label=f"{label} ({c})",
        )
        left += counts
    ax.set_yticks(range(len(strategies)))
    ax.set_yticklabels([STRATEGY_STYLE.get(s, (None, None, s))[2] for s in strategies])
    ax.invert_yaxis()
    ax.set_xlabel("episodes")
    ax.set_title("Outcome of every episode")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return save_figure(fig, path)


def plot_cells(path: Path, per_cell: Sequence[Mapping[str, Any]], robots: Sequence[int], teachers: Sequence[int],
               strategies: Sequence[str]) -> Path:  # fmt: skip
    """Success rate per robot (rows) × teacher (columns), one panel per strategy: how much cells differ."""
    n = max(1, len(strategies))
    size = (1.2 + (0.55 * len(teachers) + 1.8) * n, 2.2 + 0.4 * len(robots))
    fig, axes = plt.subplots(1, n, figsize=size, squeeze=False, layout="constrained")
    image = None
    for ax, s in zip(axes[0], strategies, strict=True):
        grid = np.full((len(robots), len(teachers)), np.nan)
        for c in per_cell:
            if c["strategy"] == s and c["n"]:
                grid[list(robots).index(c["robot_seed"]), list(teachers).index(c["teacher_seed"])] = (
                    c["successes"] / c["n"]
                )
        image = ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        for i in range(len(robots)):
            for j in range(len(teachers)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{100 * grid[i, j]:.0f}", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(teachers)), [str(t) for t in teachers])
        ax.set_yticks(range(len(robots)), [str(r) for r in robots])
        ax.set_xlabel("teacher seed")
        ax.set_ylabel("robot seed")
        ax.set_title(STRATEGY_STYLE.get(s, (None, None, s))[2], fontsize=10)
    if image is not None:
        fig.colorbar(image, ax=list(axes[0]), fraction=0.04, pad=0.02, label="success rate [0–1]")
    fig.suptitle("Success rate [%] per simulated robot and teacher")
    return save_figure(fig, path)
