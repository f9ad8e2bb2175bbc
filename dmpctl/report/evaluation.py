"""Tables and figures of ``evaluate``: the thesis's evaluation of the generalised skill (Fig. 4.8–4.10).

* :func:`plot_hole_map`: the holes in the xy plane around the taught hole, green where the insertion
  succeeded, red (one marker per failure class) where it failed: thesis Fig. 4.8 (positional) and 4.9
  (hybrid position/force).
* :func:`plot_rates_vs_radius`: success rate against the distance from the taught hole for every strategy,
  with Wilson 95 % error bars (thesis Fig. 4.10, with the uncertainty one run of 8 holes per radius has);
  evaluate and sweep draw the same figure.
* :func:`plot_success_vs_yaw`: success ratio against how far the hole is turned about the vertical, |yaw|,
  for every strategy (holes binned by |yaw|).
* :func:`plot_traces`: force and insertion depth over time for a few episodes, strategies side by side.
* :func:`plot_search_paths`: the tip's path over the surface relative to the true hole during the longest
  searches, and the distribution of the search times.
* :func:`plot_convergence`: an iterative strategy (ILC) per iteration: successes, peak force, episode time.
* :func:`success_table`: the per-radius success table as a :class:`~dmpctl.output.Table` (the CLI prints it).

Every plot function takes plain data and a path, writes the PNG atomically and returns the path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.output import Table
from dmpctl.report.png import plt, save_figure
from dmpctl.report.rates import POOLED

#: Marker and colour per outcome class: success green, failures in reds/oranges with distinct markers.
REASON_STYLE: dict[str, tuple[str, str, str]] = {
    # reason: (marker, colour, legend text)
    "success": ("o", "#2ca02c", "inserted"),
    "missed": ("X", "#d62728", "missed the hole"),
    "shallow": ("v", "#ff7f0e", "not deep enough"),
    "force_limit": ("s", "#b2182b", "force limit"),
    "protective_stop": ("D", "#67001f", "protective stop"),
    "joint_position_limit": ("P", "#8c564b", "joint limit"),
    "joint_speed_limit": ("P", "#8c564b", "joint limit"),
    "joint_acceleration_limit": ("P", "#8c564b", "joint limit"),
    "refused": ("*", "#7f7f7f", "refused (limits)"),
    "start_pose": ("^", "#7f7f7f", "not at start"),
    "timeout": ("h", "#e377c2", "timeout (phase stop)"),
    "search_timeout": ("p", "#9467bd", "search found nothing"),
    "sensor_dropout": ("d", "#17becf", "sensor dropout"),
    "sensor_freeze": ("d", "#1f9ecf", "sensor frozen"),
    "servo_timeout": ("d", "#bcbd22", "servo timeout"),
    "robot_fault": ("d", "#7f7f7f", "robot fault"),
}
STRATEGY_STYLE = {
    "positional": ("#1f77b4", "o", "position control"),
    "hybrid": ("#d62728", "s", "hybrid position/force"),
    "search": ("#2ca02c", "D", "contact + spiral search"),
    "ilc": ("#9467bd", "^", "ILC (last iteration)"),
    "align": ("#ff7f0e", "P", "search + align (square peg)"),
}
_NOT_RUN = ("x", "#bbbbbb", "not generated")
_EXTRA_COLOURS = ("#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")


def strategy_style(strategy: str, k: int) -> tuple[str, str, str]:
    """(colour, marker, legend) of a strategy; one a plugin adds gets the k-th spare colour."""
    return STRATEGY_STYLE.get(strategy, (_EXTRA_COLOURS[k % len(_EXTRA_COLOURS)], "^D<>v"[k % 5], strategy))


def _style(reason: str) -> tuple[str, str, str]:
    return REASON_STYLE.get(reason, ("X", "#d62728", reason))


def plot_hole_map(
    path: Path,
    rows: Sequence[Mapping[str, Any]],
    strategy: str,
    not_run: Sequence[Mapping[str, Any]] = (),
    title: str | None = None,
) -> Path:
    """Holes around the taught hole (origin) in the base xy plane [mm], coloured by outcome.

    ``rows``: results of one strategy with ``radius_mm``, ``angle_deg``, ``success``, ``reason``, ``hole_id``;
    ``not_run``: holes of the manifest that were refused or unreachable (grey crosses).
    """
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    radii = sorted(
        {round(float(r["radius_mm"]), 6) for r in rows}
        | {round(float(r.get("radius_mm", 0)), 6) for r in not_run}
    )
    for r in radii:
        if r > 0:
            ax.add_patch(plt.Circle((0, 0), r, fill=False, ls=":", lw=0.7, color="0.6"))
    ax.plot(0, 0, marker="+", ms=14, mew=2, color="k", ls="none", label="taught hole")
    seen: dict[str, int] = {}
    for r in rows:
        seen[r["reason"]] = seen.get(r["reason"], 0) + 1
    for reason, count in sorted(seen.items(), key=lambda kv: (kv[0] != "success", kv[0])):
        pick = [r for r in rows if r["reason"] == reason]
        a = np.deg2rad([float(r["angle_deg"]) for r in pick])
        rad = np.array([float(r["radius_mm"]) for r in pick])
        marker, color, text = _style(reason)
        ax.scatter(rad * np.cos(a), rad * np.sin(a), marker=marker, s=90, c=color, edgecolors="k",
                   linewidths=0.6, zorder=3, label=f"{text} ({count})")  # fmt: skip
    if not_run:
        a = np.deg2rad([float(r.get("angle_deg", 0.0)) for r in not_run])
        rad = np.array([float(r.get("radius_mm", 0.0)) for r in not_run])
        ax.scatter(rad * np.cos(a), rad * np.sin(a), marker=_NOT_RUN[0], s=70, c=_NOT_RUN[1], zorder=2,
                   label=f"{_NOT_RUN[2]} ({len(not_run)})")  # fmt: skip
    for r in rows:
        a = np.deg2rad(float(r["angle_deg"]))
        x, y = float(r["radius_mm"]) * np.cos(a), float(r["radius_mm"]) * np.sin(a)
        ax.annotate(
            str(r["hole_id"]), (x, y), xytext=(6, 5), textcoords="offset points", fontsize=7, color="0.3"
        )
    lim = 1.15 * max(radii + [10.0])
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("x − taught hole [mm] (base frame)")
    ax.set_ylabel("y − taught hole [mm]")
    ax.grid(alpha=0.25)
    n_ok = seen.get("success", 0)
    label = STRATEGY_STYLE.get(strategy, (None, None, strategy))[2]
    ax.set_title(title or f"{label}: {n_ok} of {len(rows)} holes inserted")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9, frameon=False)
    return save_figure(fig, path)


def plot_rates_vs_radius(path: Path, table: Sequence[Mapping[str, Any]], strategies: Sequence[str]) -> Path:
    """Rate [%] against radius with asymmetric Wilson error bars; strategies side by side at each radius."""
    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    radii = sorted({float(r["radius_mm"]) for r in table if r["radius_mm"] != POOLED})
    step = min(np.diff(radii)) if len(radii) > 1 else 30.0
    width = 0.12 * step
    for k, s in enumerate(strategies):
        rows = sorted((r for r in table if r["strategy"] == s and r["radius_mm"] != POOLED),
                      key=lambda r: float(r["radius_mm"]))  # fmt: skip
        if not rows:
            continue
        x = np.array([float(r["radius_mm"]) for r in rows]) + (k - (len(strategies) - 1) / 2) * width
        y = np.array([100 * r["rate"] for r in rows])
        err = np.array(
            [
                [100 * (r["rate"] - r["ci_low"]) for r in rows],
                [100 * (r["ci_high"] - r["rate"]) for r in rows],
            ]
        )
        color, marker, label = strategy_style(s, k)
        ax.errorbar(x, y, yerr=err, marker=marker, ms=7, lw=1.6, capsize=4, color=color, label=label)
        # k/n upright in a band above 100 %, never over a line or a bar of the strategies side by side
        for xi, r in zip(x, rows, strict=True):
            ax.annotate(f"{r['successes']}/{r['n']}", (xi, 100), xytext=(0, 7), textcoords="offset points",
                        ha="center", va="bottom", rotation=90, fontsize=7, color=color)  # fmt: skip
    ax.set_ylim(-5, 118)
    ax.set_yticks(range(0, 101, 20))
    ax.set_xlim(radii[0] - 0.5 * step, radii[-1] + 0.5 * step)
    ax.set_xticks(radii)
    ax.set_xlabel("distance of the hole from the taught hole [mm]")
    ax.set_ylabel("successful insertions [%]")
    ax.set_title("Success against distance, with Wilson 95 % intervals")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=9)
    return save_figure(fig, path)


def yaw_bins(abs_yaw: np.ndarray, per_bin: int = 10, most: int = 6) -> np.ndarray:
    """Edges [deg] of equal-width |yaw| bins from 0 to the largest |yaw|: about ``per_bin`` holes each, 2 to
    ``most`` bins."""
    top = float(np.max(abs_yaw)) if len(abs_yaw) else 0.0
    n = int(np.clip(len(abs_yaw) // per_bin, 2, most))
    return np.linspace(0.0, max(top, 1e-9) * (1 + 1e-9), n + 1)


def plot_success_vs_yaw(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Success ratio [%] against |yaw| of the hole [deg], one line per strategy (``rows``: results with
    ``strategy``, ``yaw_deg``, ``success``); each point is a bin of holes, labelled successes/holes."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    strategies = [s for s in STRATEGY_STYLE if any(r["strategy"] == s for r in rows)]
    strategies += sorted({r["strategy"] for r in rows} - set(strategies))
    edges = yaw_bins(np.abs([float(r["yaw_deg"]) for r in rows if r["strategy"] == strategies[0]]))
    width = edges[1] - edges[0]
    for k, s in enumerate(strategies):
        mine = [r for r in rows if r["strategy"] == s]
        yaw = np.abs([float(r["yaw_deg"]) for r in mine])
        ok = np.array([bool(r["success"]) for r in mine])
        which = np.clip(np.searchsorted(edges, yaw, side="right") - 1, 0, len(edges) - 2)
        pts = [(0.5 * (edges[b] + edges[b + 1]), ok[which == b]) for b in range(len(edges) - 1)]
        # strategies side by side within a bin, so that equal rates do not hide each other
        shift = (k - (len(strategies) - 1) / 2) * 0.12 * width
        pts = [(x + shift, 100.0 * v.mean(), int(v.sum()), len(v)) for x, v in pts if len(v)]
        color, marker, label = STRATEGY_STYLE.get(s, ("0.3", "^", s))
        ax.plot(
            [p[0] for p in pts], [p[1] for p in pts], marker=marker, ms=7, lw=1.8, color=color, label=label
        )
        for x, y, n_ok, n in pts:
            ax.annotate(f"{n_ok}/{n}", (x, y), xytext=(0, 8 if k % 2 == 0 else -14), textcoords="offset points",
                        ha="center", fontsize=8, color=color)  # fmt: skip
    for e in edges[1:-1]:
        ax.axvline(e, color="0.85", lw=0.8, zorder=0)
    ax.set_ylim(-8, 112)
    ax.set_xlabel("|yaw| of the hole about the vertical [deg] (bins between the grey lines)")
    ax.set_ylabel("successful insertions [%]")
    ax.set_title("Orientation generalisation: success against the hole's yaw")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(loc="lower left", fontsize=9)
    return save_figure(fig, path)


def plot_traces(
    path: Path, episodes: Sequence[Mapping[str, Any]], demonstrated_depth_mm: float | None = None
) -> Path:
    """Force magnitude and insertion depth over time; one column per strategy, one line per episode.

    ``episodes``: dicts with ``strategy``, ``label``, ``t`` (s), ``force`` (N), ``depth`` (mm), ``success``.
    """
    strategies = [s for s in STRATEGY_STYLE if any(e["strategy"] == s for e in episodes)]
    strategies += sorted({e["strategy"] for e in episodes} - set(strategies))
    ncol = max(1, len(strategies))
    fig, axes = plt.subplots(2, ncol, figsize=(5.6 * ncol, 6.0), sharex="col", squeeze=False)
    colors = plt.cm.tab10(np.arange(10))
    labels = sorted({e["label"] for e in episodes})
    color_of = {lab: colors[i % 10] for i, lab in enumerate(labels)}
    for c, s in enumerate(strategies):
        ax_f, ax_d = axes[0, c], axes[1, c]
        for e in (e for e in episodes if e["strategy"] == s):
            ls = "-" if e["success"] else "--"
            tag = "ok" if e["success"] else e.get("reason", "failed")
            ax_f.plot(
                e["t"], e["force"], ls=ls, lw=1.1, color=color_of[e["label"]], label=f"{e['label']} ({tag})"
            )
            ax_d.plot(e["t"], e["depth"], ls=ls, lw=1.3, color=color_of[e["label"]])
        if demonstrated_depth_mm is not None:
            ax_d.axhline(demonstrated_depth_mm, color="k", lw=0.8, ls=":", label="demonstrated depth")
            ax_d.legend(loc="lower right", fontsize=8, frameon=False)
        ax_d.axhline(0.0, color="0.5", lw=0.6)  # the rim
        # the insertion is what matters: from shortly before the first contact to the end, near the rim
        t0 = _first_contact([e for e in episodes if e["strategy"] == s])
        if t0 is not None:  # 6 s from the first contact show the insertion and its settling
            end = max(float(e["t"][-1]) for e in episodes if e["strategy"] == s)
            ax_d.set_xlim(max(0.0, t0 - 0.4), min(end, t0 + 6.0))
        deepest = max((float(np.max(e["depth"])) for e in episodes if e["strategy"] == s), default=20.0)
        ax_d.set_ylim(-8.0, max(deepest, demonstrated_depth_mm or 0.0) + 4.0)
        ax_f.set_title(STRATEGY_STYLE.get(s, (None, None, s))[2])
        ax_f.set_ylabel("|F| at the tool [N]")
        ax_d.set_ylabel("tip below the rim [mm]")
        ax_d.set_xlabel("t [s]")
        ax_f.grid(alpha=0.3)
        ax_d.grid(alpha=0.3)
        ax_f.legend(loc="upper left", fontsize=7, frameon=False)
        top = max(
            (float(np.max(e["force"])) for e in episodes if e["strategy"] == s and len(e["force"])),
            default=1.0,
        )
        ax_f.set_ylim(0, min(top * 1.1, 200.0) + 1.0)  # impact spikes clipped at 200 N for readability
    fig.suptitle("Force and insertion depth of selected episodes (dashed: failed)", y=1.0)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_search_paths(
    path: Path, searches: Sequence[Mapping[str, Any]], clearance_mm: float | None = None
) -> Path:
    """Left: the peg tip relative to the true hole axis [mm] from contact on (search, then insertion) for the
    episodes that carry ``x_mm``/``y_mm``/``phase``; the hole's radial clearance (half the diametral
    ``clearance_mm``; None: the thesis's hole) and capture radius drawn. Right: the search times (contact to
    hole found) of every search that found the hole."""
    from dmpctl import scenario

    clearance = (
        1000.0 * (scenario.HOLE_DIAMETER - scenario.PEG_DIAMETER) / 2.0
        if clearance_mm is None
        else clearance_mm / 2.0
    )
    capture = clearance + 1000.0 * scenario.HOLE_CHAMFER
    fig, (ax, ah) = plt.subplots(1, 2, figsize=(12.0, 5.4), gridspec_kw={"width_ratios": [1.15, 1.0]})
    colors = plt.cm.tab10(np.arange(10))
    drawn = [e for e in searches if "x_mm" in e]
    for i, e in enumerate(drawn):
        x, y, ph = np.asarray(e["x_mm"]), np.asarray(e["y_mm"]), np.asarray(e["phase"])
        c = colors[i % 10]
        srch = ph == 3
        ax.plot(x[srch], y[srch], lw=1.0, color=c,
                label=f"hole {e['hole_id']} ({e['radius_mm']:g} mm): {'ok' if e['success'] else e['reason']}")  # fmt: skip
        ax.plot(x[~srch], y[~srch], lw=2.0, color=c, alpha=0.6)
        if len(x):
            ax.plot(x[0], y[0], "o", color=c, ms=6)
    for r, ls, text in ((clearance, "-", "clearance"), (capture, "--", "chamfer (capture)")):
        ax.add_patch(plt.Circle((0, 0), r, fill=False, ls=ls, lw=1.0, color="k", label=f"{text} {r:.2g} mm"))
    ax.plot(0, 0, "k+", ms=12, mew=2)
    ax.set_aspect("equal")
    ax.set_xlabel("tip − hole axis, x [mm] (base frame)")
    ax.set_ylabel("tip − hole axis, y [mm]")
    ax.set_title("search paths from contact (dot): thin = searching, thick = inserting")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=2, frameon=False)
    times = [float(e["search_s"]) for e in searches if e.get("search_s") is not None]
    if times:
        ah.hist(times, bins=min(20, max(5, len(times) // 2)), color="#2ca02c", edgecolor="k", alpha=0.8)
        med = float(np.median(times))
        ah.axvline(med, color="k", ls="--", lw=1.0, label=f"median {med:.2f} s")
        ah.legend(fontsize=9)
    ah.set_xlabel("search time: contact to hole found [s]")
    ah.set_ylabel("episodes")
    n_all = len(searches)
    ah.set_title(f"{len(times)} of {n_all} searches found the hole")
    ah.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_convergence(
    path: Path, per_iteration: Mapping[str, Sequence[Mapping[str, Any]]], rows: Sequence[Mapping[str, Any]]
) -> Path:
    """Per iteration of each iterative strategy: successes, the learning error ‖e_j‖ (what the controller still
    had to correct), peak force and episode time; per hole (thin lines) and their medians (thick)."""
    fig, axes = plt.subplots(1, 4, figsize=(17.0, 4.2))
    for strategy, per in per_iteration.items():
        it = [p["iteration"] for p in per]
        color = STRATEGY_STYLE.get(strategy, ("0.3",))[0]
        axes[0].plot(it, [100.0 * p["successes"] / p["n"] for p in per], "o-", color=color, label=strategy)
        for hole in sorted({r["hole_id"] for r in rows if r["strategy"] == strategy}):
            mine = sorted((r for r in rows if r["strategy"] == strategy and r["hole_id"] == hole),
                          key=lambda r: r["iteration"])  # fmt: skip
            x = [r["iteration"] for r in mine]
            for ax, key in zip(axes[1:], ("error_mm", "peak_force_n", "duration_s"), strict=True):
                if all(r.get(key) is not None for r in mine):
                    ax.plot(x, [r[key] for r in mine], lw=0.7, alpha=0.5, color=color)
        for ax, key in zip(
            axes[1:], ("median_error_mm", "median_peak_force_n", "median_duration_s"), strict=True
        ):
            if all(p.get(key) is not None for p in per):
                ax.plot(it, [p[key] for p in per], "o-", lw=2.2, color="k", label="median")
        for ax in axes:
            ax.set_xticks(it)
    axes[0].set_ylim(-5, 105)
    labels = (
        "holes inserted [%]",
        "‖e_j‖: correction still needed [mm]",
        "peak force [N]",
        "episode time [s]",
    )
    for ax, label in zip(axes, labels, strict=True):
        ax.set_xlabel("iteration")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Iterative learning: every hole's attempts")
    fig.tight_layout()
    return save_figure(fig, path)


def _first_contact(episodes: Sequence[Mapping[str, Any]], threshold_n: float = 2.0) -> float | None:
    times = [
        float(e["t"][np.argmax(e["force"] > threshold_n)])
        for e in episodes
        if np.any(e["force"] > threshold_n)
    ]
    return min(times) if times else None


def success_table(summary: Mapping[str, Any]) -> Table:
    """The summary's success ratios per radius and strategy, and overall, as a table."""
    strategies = list(summary.get("strategies", []))
    table = Table(title="insertion success per distance from the taught hole")
    table.add_column("radius [mm]", justify="right")
    for s in strategies:
        table.add_column(STRATEGY_STYLE.get(s, (None, None, s))[2], justify="right")
    cells: dict[tuple[float, str], str] = {}
    radii: list[float] = []
    approach: dict[float, str] = {}  # the plans' warp explains misses: shown beside the rates
    for r in summary.get("per_radius", []):
        key = float(r["radius_mm"])
        if key not in radii:
            radii.append(key)
        cells[(key, r["strategy"])] = f"{r['successes']}/{r['n']}  {100 * r['ratio']:5.1f} %"
        if "max_approach_z_mm" in r:
            approach[key] = f"{r['max_approach_xy_mm']:.2f} / {r['max_approach_z_mm']:+.2f}"
    if approach:
        table.add_column("approach Δxy / Δz [mm]", justify="right")
    for key in sorted(radii):
        table.add_row(f"{key:g}", *[cells.get((key, s), "–") for s in strategies],
                      *([approach.get(key, "–")] if approach else []))  # fmt: skip
    overall = summary.get("overall", {})
    table.add_row(
        "all", *[f"{overall[s]['successes']}/{overall[s]['n']}  {100 * overall[s]['ratio']:5.1f} %" if s in overall else "–"
                 for s in strategies], *([""] if approach else []), style="bold",
    )  # fmt: skip
    return table
