"""The figures of `corridor-rl plot`, drawn with matplotlib's Agg canvas (no pyplot, no GUI).

Each function takes `ax=None` (or `axes=None`) and returns what it drew on, so the figures
compose and test: pass axes to draw into your own figure, or leave them out for a new one.
Only this module imports matplotlib, so `corridor-rl train` never does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap, LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from corridor_rl.report.analysis import QMap
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.obstacles import optimum

REWARD_COLOR = "#b8e0b0"
WALL_COLOR = "0.15"
OBSTACLE_COLOR = "0.6"
UNREACHABLE_COLOR = "0.35"
OPTIMUM_COLOR = "black"


def new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)  # Agg, whatever backend pyplot would pick
    return fig


def save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=150)
    return path


def legend_below(ax, handles=None) -> None:
    """The legend in two columns below the axes, the figure made taller to hold it: for
    figures whose curves spread from the optimum to the cut-off, where a legend inside the
    axes covers one of them."""
    handles = handles if handles is not None else ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2,
              fontsize=7, frameon=False)  # fmt: skip
    fig = ax.figure
    fig.set_size_inches(fig.get_figwidth(), fig.get_figheight() + 0.22 * (len(handles) + 1) / 2)


def wrap_title(text: str, width: int = 70) -> str:
    """A title in lines that fit the figure, however long the group's name."""
    import textwrap

    return "\n".join(textwrap.wrap(text, width=width, break_on_hyphens=False)) or text


def panels(n: int, columns: int = 2) -> Figure:
    """A figure of n panels of Figure 4's size, `columns` wide (one per sweep)."""
    rows = -(-n // columns)
    fig = new_figure(7.5 * min(n, columns), 4.6 * rows)
    fig.subplots(rows, min(n, columns), squeeze=False)
    for ax in fig.axes[n:]:
        ax.set_visible(False)
    return fig


MANY_LINES = 6  # more groups than this: the legend goes beside the axes, not over the lines
X_LABELS = {
    "round": "training round (episodes trained)",
    "env_steps": "environment steps of training (mean over seeds)",
}


def _as_list(value) -> list:
    return list(value) if isinstance(value, Sequence) and not isinstance(value, str) else [value]


# -- Figure 4 ---------------------------------------------------------------------------------
def plot_steps_to_goal(
    curves: Mapping[str, pd.DataFrame],
    optimal_steps: float | Sequence[float],
    phase_switch: int | Sequence[int] = (),
    cutoff: int | Sequence[int] | None = None,
    episodes: int | None = None,
    ax=None,
    x: str = "round",
    title: str = "",
    legend: str = "inside",
):
    """Steps to goal against training round (or `x="env_steps"`: the training transitions
    taken before each evaluation, a curve's `env_steps` column), one line per group.

    `curves` maps a group's label to its learning curve (columns round, mean, low, high,
    seeds); the band is drawn where low/high are finite (two seeds or more). `phase_switch`:
    the last round(s) of phase one or, against env_steps, where it ended (a mapping of curve
    labels to theirs: `_phase_two_lines`); `cutoff`: the step limit of an episode; `episodes`: how
    many evaluation episodes each point averages, for the axis label; `legend`: "inside" the
    axes (beside them for many lines), or "below" them (legend_below)."""
    if ax is None:
        ax = new_figure(7.5, 4.6).add_subplot()
    values = []
    banded = False
    for i, (label, curve) in enumerate(curves.items()):
        color = f"C{i % 10}"
        seeds = int(curve["seeds"].iloc[0])
        ax.plot(
            curve[x],
            curve["mean"],
            marker="o",
            markersize=4,
            linewidth=1.6,
            color=color,
            label=f"{label} ({seeds} seed{'' if seeds == 1 else 's'})",
            zorder=3,
        )
        values.append(curve["mean"].to_numpy())
        band = np.isfinite(curve["low"]) & np.isfinite(curve["high"])
        if band.any():
            ax.fill_between(
                curve[x],
                curve["low"].where(band),
                curve["high"].where(band),
                color=color,
                alpha=0.2,
                linewidth=0,
                zorder=2,
            )
            values += [curve["low"][band].to_numpy(), curve["high"][band].to_numpy()]
            banded = True
    handles, _ = ax.get_legend_handles_labels()
    if banded:
        handles.append(Patch(color="0.5", alpha=0.3, label="95% bootstrap CI over seeds"))
    handles += _reference_lines(ax, list(curves), optimal_steps, "optimum", "--", "black")
    values += [np.array(_as_list(optimal_steps), dtype=float)]
    if cutoff is not None:
        handles += _reference_lines(ax, list(curves), cutoff, "episode cut off", ":", "0.55")
    handles += _phase_two_lines(ax, list(curves), phase_switch, x)
    everything = np.concatenate(values) if values else np.array([1.0])
    everything = everything[np.isfinite(everything) & (everything > 0)]
    if len(everything) and everything.max() / everything.min() > 10:
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    log = ", log scale" if ax.get_yscale() == "log" else ""
    ax.set_ylabel(f"steps to goal (steps{log})")
    per = f"the mean of {episodes} evaluation episodes" if episodes else "each evaluation's mean"
    ax.set_title(
        f"Steps to goal during training{title}\n(each point: the mean over seeds of {per})",
        fontsize=10,
    )
    ax.set_xlabel(X_LABELS[x])
    ax.grid(True, which="major", alpha=0.3)
    if legend == "below":
        legend_below(ax, handles)
    elif len(curves) > MANY_LINES:  # beside the axes, the figure widened to hold it
        fig = ax.figure
        if len(fig.axes) == 1:  # a figure of its own (a panel's figure keeps its size)
            fig.set_size_inches(
                fig.get_figwidth() + 4.5, max(fig.get_figheight(), 0.2 * len(handles))
            )
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=7)
    else:
        ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.9)
    return ax


REFERENCE_TEXT = {
    "optimum": "optimum ({}), the shortest path",
    "episode cut off": "episode cut off ({}, goal not reached)",
}


def _reference_lines(ax, labels: list[str], value, kind: str, style: str, color) -> list:
    """The optimum's (or the cut-off's) horizontal line: one per distinct value where every
    group shares it; where the groups' corridors (or max_steps) differ, each group's line in
    its curve's colour, with one legend entry listing the values, so that the legend stays
    the width of its longest group name however many groups differ (naming each line's
    groups made a legend wider than the figure)."""
    values = _as_list(value)
    text = REFERENCE_TEXT[kind]
    if len(set(values)) == 1 or len(values) != len(labels):
        return [
            ax.axhline(
                v, color=color, linestyle=style, linewidth=1, label=text.format(f"{v:g} steps")
            )
            for v in sorted(set(values))
        ]
    for i, v in enumerate(values):  # a value two groups share: in the neutral colour
        own = values.count(v) == 1
        ax.axhline(v, color=f"C{i % 10}" if own else color, linestyle=style, linewidth=1, alpha=0.8)
    listed = ", ".join(f"{v:g}" for v in sorted(set(values)))
    label = text.format(f"{listed} steps") + ": in each group's colour"
    return [Line2D([], [], color=color, linestyle=style, linewidth=1, label=label)]


def _phase_two_lines(ax, labels: list[str], phase_switch, x: str) -> list:
    """Where phase two starts: x positions, or a mapping of curve labels to theirs (against
    env_steps each group had taken its own number of steps by then). One grey line per
    position (one legend entry for them all), or, when the curves' positions differ, one per
    curve in its colour; returns the legend handles."""
    style = {"linestyle": "-.", "linewidth": 1}
    if isinstance(phase_switch, Mapping):
        at = {label: phase_switch[label] for label in labels if label in phase_switch}
        if len(set(at.values())) > 1:
            for i, label in enumerate(labels):
                if label in at:
                    ax.axvline(at[label], color=f"C{i % 10}", **style)
            label = "phase two starts (each group's line in its colour)"
            return [Line2D([], [], color="0.35", label=label, **style)]
        phase_switch = list(at.values())
    positions = sorted(set(_as_list(phase_switch)))
    if not positions:
        return []
    lines = [ax.axvline(v, color="0.35", **style) for v in positions]
    if x == "round":
        after = f"round{'s' if len(positions) > 1 else ''} " + ", ".join(
            f"{v:.0f}" for v in positions
        )
    else:
        after = ", ".join(f"{v:,.0f}" for v in positions) + " steps"
    lines[0].set_label(f"phase two starts (learned control after {after})")  # one entry for all
    return lines[:1]


# -- the corridor -----------------------------------------------------------------------------
def draw_corridor(env: EnvConfig, ax, start: bool = True):
    """The corridor to scale: walls, the reward area and the start disc (radius to scale)."""
    goal_y = env.length - env.reward_depth
    ax.add_patch(
        Rectangle(
            (0, goal_y),
            env.width,
            env.reward_depth,
            facecolor=REWARD_COLOR,
            edgecolor="none",
            zorder=0,
        )
    )
    ax.text(
        env.width / 2,
        goal_y + env.reward_depth / 2,
        "reward area",
        ha="center",
        va="center",
        fontsize=8,
        color="#2d6a27",
        zorder=1,
    )
    ax.add_patch(
        Rectangle(
            (0, 0),
            env.width,
            env.length,
            fill=False,
            edgecolor=WALL_COLOR,
            linewidth=2.5,
            zorder=4,
        )
    )
    draw_obstacles(env, ax)
    if start:
        ax.add_patch(
            Circle(
                (env.start_x, env.start_y),
                env.robot_radius,
                facecolor=(1, 1, 1, 0.6),
                edgecolor="black",
                linewidth=1.2,
                zorder=5,
            )
        )
    pad = 0.03 * env.width
    ax.set_xlim(-pad, env.width + pad)
    ax.set_ylim(-pad, env.length + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px)")
    return ax


def draw_obstacles(env: EnvConfig, ax):
    """Each obstacle to scale, clipped to the corridor (a buttress reaches into its wall), and,
    dashed, the disc grown by the robot's radius that the robot's centre cannot enter."""
    inside = Rectangle((0, 0), env.width, env.length, transform=ax.transData)
    for x, y, radius in env.obstacles:
        for patch in (
            Circle((x, y), radius, facecolor=OBSTACLE_COLOR, edgecolor=WALL_COLOR, zorder=4),
            Circle(
                (x, y),
                radius + env.robot_radius,
                fill=False,
                edgecolor=WALL_COLOR,
                linestyle=(0, (2, 2)),
                linewidth=0.7,
                zorder=4,
            ),
        ):
            ax.add_patch(patch)
            patch.set_clip_path(inside)
    return ax


def optimal_path(env: EnvConfig) -> np.ndarray:
    """The shortest collision-free path of the robot's centre, as (x, y) rows."""
    path = optimum(
        env.width,
        env.length,
        env.robot_radius,
        env.reward_depth,
        env.obstacles,
        env.start_x,
        env.start_y,
    )
    return np.array(path.points, dtype=np.float64).reshape(-1, 2)


# -- Figure 5 ---------------------------------------------------------------------------------
def plot_paths(paths: pd.DataFrame, episodes: pd.DataFrame, env: EnvConfig, ax=None):
    """The evaluation paths of one round: `paths` holds its poses (episode, step, x, y) and
    `episodes` its eval.csv rows (episode, steps, success)."""
    if ax is None:
        ax = new_figure(3.6, 8).add_subplot()
    draw_corridor(env, ax)
    best = optimal_path(env)
    ax.plot(
        best[:, 0],
        best[:, 1],
        color=OPTIMUM_COLOR,
        linestyle=(0, (4, 3)),
        linewidth=0.9,
        alpha=0.8,
        zorder=3.5,
    )
    outcome = episodes.set_index("episode")
    for k, (episode, poses) in enumerate(paths.groupby("episode", sort=True)):
        poses = poses.sort_values("step")
        color = f"C{k % 10}"
        ax.plot(poses["x"], poses["y"], color=color, linewidth=0.8, alpha=0.85, zorder=3)
        success = bool(outcome.loc[episode, "success"]) if episode in outcome.index else False
        ax.plot(
            poses["x"].iloc[-1],
            poses["y"].iloc[-1],
            marker="*" if success else "X",
            markersize=11 if success else 8,
            markerfacecolor=color,
            markeredgecolor="black",
            markeredgewidth=0.6,
            linestyle="none",
            zorder=6,
        )
    return ax


def _round_title(round_: int, episodes: pd.DataFrame) -> str:
    when = "before training" if round_ == 0 else f"after {round_} training rounds"
    n, reached = len(episodes), int(episodes["success"].sum())
    return (
        f"round {round_}: {when}\n{reached} of {n} episodes reached the goal\n"
        f"mean {episodes['steps'].mean():.0f} steps"
    )


def plot_paths_early_late(
    paths: pd.DataFrame, eval_df: pd.DataFrame, env: EnvConfig, title: str = "", axes=None
):
    """Figure 5: the paths of the first and the last recorded evaluation, side by side."""
    if axes is None:
        fig = new_figure(7.2, 9.0)
        axes = fig.subplots(1, 2, sharey=True)
    rounds = sorted(paths["round"].unique())
    chosen = [rounds[0], rounds[-1]]
    for ax, round_ in zip(axes, chosen, strict=True):
        episodes = eval_df[eval_df["round"] == round_]
        plot_paths(paths[paths["round"] == round_], episodes, env, ax=ax)
        ax.set_title(_round_title(round_, episodes), fontsize=9)
    axes[1].set_ylabel("")
    fig = axes[0].figure
    marker_kw = {"linestyle": "none", "markeredgecolor": "black", "markeredgewidth": 0.6}
    handles = [
        Line2D([], [], color="C0", linewidth=0.8, label="path (one colour per episode)"),
        Line2D(
            [],
            [],
            marker="o",
            markersize=7,
            markerfacecolor="white",
            label="start (robot to scale)",
            **marker_kw,
        ),
        Line2D(
            [],
            [],
            marker="*",
            markersize=11,
            markerfacecolor="C1",
            label="reached the goal",
            **marker_kw,
        ),
        Line2D(
            [],
            [],
            marker="X",
            markersize=8,
            markerfacecolor="C1",
            label=f"cut off at {env.max_steps} steps",
            **marker_kw,
        ),
        Line2D(
            [],
            [],
            color=OPTIMUM_COLOR,
            linestyle=(0, (4, 3)),
            linewidth=0.9,
            label="shortest path (the optimum)",
        ),
        Patch(facecolor=REWARD_COLOR, label="reward area"),
    ]
    if env.obstacles:
        handles += [
            Patch(facecolor=OBSTACLE_COLOR, edgecolor=WALL_COLOR, label="obstacle"),
            Line2D(
                [],
                [],
                color=WALL_COLOR,
                linestyle=(0, (2, 2)),
                linewidth=0.7,
                label="no-go for the robot's centre",
            ),
        ]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=11)
    return axes


# -- the Q-value map --------------------------------------------------------------------------
def plot_q_map(qmap: QMap, env: EnvConfig, title: str = "", ax=None):
    """max_a Q over the corridor at one heading. Cells where every action falls back to
    q_default (HEDGER refuses to extrapolate) are hatched, not coloured."""
    if ax is None:
        ax = new_figure(5.6, 8.6).add_subplot()
    x0, x1 = qmap.x_edges[0], qmap.x_edges[-1]
    y0, y1 = qmap.y_edges[0], qmap.y_edges[-1]
    ax.add_patch(
        Rectangle(
            (x0, y0),
            x1 - x0,
            y1 - y0,
            facecolor="0.93",
            edgecolor="0.55",
            hatch="////",
            linewidth=0,
            zorder=0.5,
        )
    )
    unreachable = qmap.unreachable
    if unreachable is None:
        unreachable = np.zeros_like(qmap.fell_back)
    if unreachable.any():
        ax.pcolormesh(
            qmap.x_edges,
            qmap.y_edges,
            np.ma.masked_array(np.zeros(unreachable.shape), mask=~unreachable),
            cmap=ListedColormap([UNREACHABLE_COLOR]),
            shading="flat",
            zorder=1,
            rasterized=True,
        )
    shown = qmap.value[~qmap.fell_back & ~unreachable]
    norm, values, scale_note = None, qmap.value, ""
    if len(shown) and shown.min() >= 0 and shown.max() > 0:
        vmax = float(shown.max())
        if np.median(shown) < vmax / 30:  # most of the corridor near 0: a linear scale hides it
            vmin = vmax / 1000
            norm = LogNorm(vmin=vmin, vmax=vmax)
            values = np.maximum(values, vmin)
            scale_note = ", log scale"
    masked = np.ma.masked_array(values, mask=qmap.fell_back | unreachable)
    mesh = ax.pcolormesh(
        qmap.x_edges,
        qmap.y_edges,
        masked,
        cmap="viridis",
        norm=norm,
        shading="flat",
        zorder=1,
        rasterized=True,
    )
    draw_corridor(env, ax, start=True)
    colorbar = ax.figure.colorbar(
        mesh, ax=ax, shrink=0.8, pad=0.02, extend="min" if norm is not None else "neither"
    )
    if norm is not None:
        colorbar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    heading_deg = math.degrees(qmap.heading)
    if env.actions == "continuous":  # the maximiser of docs/design.md §6.1: lattice, then Brent
        label, hatched = "$\\max_u Q(s, u)$ (lattice + Brent)", "no lattice point predicted ok"
    else:
        label, hatched = "$\\max_a Q(s, a)$", "every action falls back"
    colorbar.set_label(
        f"greedy value {label} facing {heading_deg:g}° (the far end){scale_note}\n"
        f"hatched: {hatched}, q_default = {qmap.q_default:g}",
        fontsize=9,
    )
    share = qmap.fell_back[~unreachable].mean() if (~unreachable).any() else 0.0
    where = "of the reachable cells" if unreachable.any() else "of the cells"
    note = (
        "\ndark grey: inside an obstacle grown by the robot's radius" if unreachable.any() else ""
    )
    ax.set_title(
        (title + "\n" if title else "")
        + f"hatched: HEDGER refuses to extrapolate, {share:.0%} {where}{note}",
        fontsize=9,
    )
    return ax
