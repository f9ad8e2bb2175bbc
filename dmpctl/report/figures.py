"""The thesis's figures (Fig. 4.1–4.7) as PNG files: demonstrations against the learned equivalent
trajectory in task and joint space, force profiles, and generated trajectories per radius.

Every function takes plain arrays and a path, writes the PNG atomically and returns the path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dmpctl.report.png import plt, save_figure

DEMO_STYLE = {"lw": 0.9, "alpha": 0.55}
MODEL_STYLE = {"lw": 2.2, "color": "k"}


def plot_demos_vs_model(
    path: Path,
    demos: Sequence[tuple[np.ndarray, np.ndarray]],
    model: tuple[np.ndarray, np.ndarray],
    names: Sequence[str],
    units: Sequence[str],
    title: str,
    scale: Sequence[float] | None = None,
) -> Path:
    """One panel per DOF: every demonstration (thin) and the learned equivalent trajectory (thick, black).

    ``demos`` and ``model`` are (t, Y) pairs with Y of shape (T, D); ``scale`` multiplies each DOF for display
    (e.g. 1000 for metres shown in mm).
    """
    d = len(names)
    scale = np.ones(d) if scale is None else np.asarray(scale, dtype=float)
    ncols = 3 if d > 4 else d
    nrows = int(np.ceil(d / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 2.8 * nrows), squeeze=False)
    colors = plt.cm.viridis(np.linspace(0.05, 0.9, max(len(demos), 1)))
    for j in range(d):
        ax = axes.flat[j]
        for k, (t, y) in enumerate(demos):
            label = f"demo {k + 1}" if j == 0 else None
            ax.plot(t, y[:, j] * scale[j], color=colors[k], label=label, **DEMO_STYLE)
        ax.plot(model[0], model[1][:, j] * scale[j], label="learned" if j == 0 else None, **MODEL_STYLE)
        ax.set_title(names[j], fontsize=10)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(units[j])
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[d:]:
        ax.set_visible(False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.07 if nrows == 1 else 0.04, 1, 1))
    fig.legend(loc="lower center", fontsize=8, ncol=min(len(demos) + 1, 10), frameon=False)
    return save_figure(fig, path)


def plot_paths_3d(
    path: Path,
    demos: Sequence[np.ndarray],
    model: np.ndarray,
    goal: np.ndarray,
    title: str,
) -> Path:
    """Tool-point paths in the base frame (mm): demonstrations, learned equivalent path, taught hole."""
    fig = plt.figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    colors = plt.cm.viridis(np.linspace(0.05, 0.9, max(len(demos), 1)))
    for k, p in enumerate(demos):
        ax.plot(*(p.T * 1000), color=colors[k], label=f"demo {k + 1}", **DEMO_STYLE)
    ax.plot(*(model.T * 1000), label="learned", **MODEL_STYLE)
    ax.scatter(*(goal * 1000), color="r", s=40, label="taught hole")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left")
    return save_figure(fig, path)


def plot_generated(
    path: Path,
    tool_paths: Sequence[np.ndarray],
    times: np.ndarray,
    radii_mm: Sequence[float],
    holes: np.ndarray,
    taught: np.ndarray,
    title: str,
    approach: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
) -> Path:
    """Generated trajectories per radius (thesis Fig. 4.7): top view of the tool path and height over time,
    and, given ``approach``, each path's height against the demonstrated approach carried to its hole.

    ``tool_paths[i]`` is the (T, 3) tool-point path of hole i [m]; ``holes`` (H, 3) their targets;
    ``approach[i]`` (t, dz) [s, m] hole i's vertical deviation over the approach window.
    """
    radii_mm = np.asarray(radii_mm, dtype=float)
    groups = sorted(set(np.round(radii_mm, 6)))
    panels = 3 if approach else 2
    fig, axes = plt.subplots(1, panels, figsize=(6 * panels, 5.2))
    ax_top, ax_z = axes[0], axes[1]
    cmap = plt.cm.plasma(np.linspace(0.0, 0.85, max(len(groups), 1)))
    for g, r in enumerate(groups):
        idx = np.flatnonzero(np.isclose(radii_mm, r))
        for n, i in enumerate(idx):
            p = tool_paths[i] * 1000
            label = f"r = {r:g} mm" if n == 0 else None
            ax_top.plot(p[:, 0], p[:, 1], color=cmap[g], lw=0.8, label=label)
            ax_z.plot(times, p[:, 2], color=cmap[g], lw=0.8, label=label)
            if approach:
                axes[2].plot(approach[i][0], approach[i][1] * 1000, color=cmap[g], lw=0.8, label=label)
        ax_top.scatter(holes[idx, 0] * 1000, holes[idx, 1] * 1000, color=cmap[g], s=14, zorder=3)
    ax_top.scatter(*(taught[:2] * 1000), marker="*", color="r", s=120, zorder=4, label="taught hole")
    ax_top.set_aspect("equal", adjustable="datalim")
    ax_top.set_xlabel("x [mm]")
    ax_top.set_ylabel("y [mm]")
    ax_top.set_title("tool path, top view (base frame)")
    ax_top.grid(alpha=0.3)
    ax_top.legend(fontsize=8)
    ax_z.set_xlabel("t [s]")
    ax_z.set_ylabel("z [mm]")
    ax_z.set_title("tool height")
    ax_z.grid(alpha=0.3)
    if approach:
        axes[2].axhline(0.0, color="k", lw=0.8)
        axes[2].set_xlabel("t [s]")
        axes[2].set_ylabel("z − demonstrated approach at the hole [mm]")
        axes[2].set_title("approach height against the demonstrated one (last 35 mm)")
        low, high = axes[2].get_ylim()  # at least ±1 mm: a kept approach reads as the flat 0 it is
        axes[2].set_ylim(min(low, -1.0), max(high, 1.0))
        axes[2].ticklabel_format(axis="y", useOffset=False, style="plain")
        axes[2].grid(alpha=0.3)
        axes[2].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)
