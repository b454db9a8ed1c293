"""`corridor-rl animate`: an evaluation episode of a run, or a demonstration, as a GIF or MP4.

Drawn like Figure 5 (`plotting.draw_corridor`: the corridor to scale, the reward area, the start
disc), with one frame per pose: the robot's disc to scale, a line along its heading and the path
so far. Written with matplotlib's animation writers: Pillow for `.gif` (it ships with
matplotlib), ffmpeg for `.mp4` where ffmpeg is installed. Mistakes end in one line on stderr and
exit code 2; nothing is written but `--out`.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from corridor_rl.cli.args import fail, parse
from corridor_rl.cli.parser import command_parser

FORMATS = (".gif", ".mp4")


class AnimateError(Exception):
    """A one-line message for the user."""


@dataclass
class Clip:
    """What to animate: poses (n + 1) x 3 in the corridor `env`, and a caption."""

    poses: np.ndarray
    success: bool
    env: object  # EnvConfig
    caption: str
    default_out: Path  # where --out goes when not given: beside the source


def run_clip(run_dir: Path, round_: int | None, episode: int | None) -> Clip:
    from corridor_rl.report.analysis import PlotError, load_paths, load_run

    try:
        run = load_run(run_dir)
        paths = load_paths(run)
    except PlotError as ex:
        raise AnimateError(str(ex)) from None
    rounds = sorted(int(r) for r in paths["round"].unique())
    round_ = rounds[-1] if round_ is None else round_
    if round_ not in rounds:
        raise AnimateError(
            f"{run_dir}: --round {round_} not recorded in paths.csv; recorded: "
            f"{', '.join(map(str, rounds))}"
        )
    in_round = paths[paths["round"] == round_]
    episodes = sorted(int(e) for e in in_round["episode"].unique())
    episode = episodes[0] if episode is None else episode
    if episode not in episodes:
        raise AnimateError(
            f"{run_dir}: --episode {episode} not in round {round_}; episodes: "
            f"{episodes[0]}..{episodes[-1]}"
        )
    poses = in_round[in_round["episode"] == episode].sort_values("step")
    row = run.eval[(run.eval["round"] == round_) & (run.eval["episode"] == episode)]
    teacher = run.config.teacher.name
    return Clip(
        poses[["x", "y", "heading"]].to_numpy(dtype=float),
        bool(row["success"].iloc[0]),
        run.config.env,
        f"seed {run.seed}, teacher {teacher}: evaluation after round {round_}, episode {episode}",
        Path(run_dir) / f"animation-round{round_}-episode{episode}.gif",
    )


def demo_clip(path: Path, round_: int | None, episode: int | None) -> Clip:
    from corridor_rl.learn.demos import DemoError, load
    from corridor_rl.sim.config import EnvConfig

    if round_ is not None:
        raise AnimateError(f"--round {round_}: only for a run directory, not a demonstration file")
    try:
        demos = load(path)
    except DemoError as ex:
        raise AnimateError(str(ex)) from None
    episode = 0 if episode is None else episode
    if not 0 <= episode < len(demos.episodes):
        raise AnimateError(
            f"{path}: --episode {episode} not in the file; episodes: 0..{len(demos.episodes) - 1}"
        )
    try:
        fields = EnvConfig.__dataclass_fields__
        env = EnvConfig(**{k: v for k, v in demos.env.items() if k in fields})
    except (TypeError, ValueError) as ex:
        raise AnimateError(f"{path}: a corridor this version cannot draw ({ex})") from None
    demo = demos.episodes[episode]
    return Clip(
        demo.poses,
        demo.success,
        env,
        f"{demos.source}: episode {episode}",
        path.with_name(f"{path.stem}-episode{episode}.gif"),
    )


def animate(clip: Clip, out: Path, fps: int = 15, progress: bool = True, dpi: int = 100) -> int:
    """Write the animation; returns the number of frames (one per pose). The frames go to a
    file beside `out`, renamed to it once whole: an error or Ctrl-C leaves `out` as it was (a
    writer's `saving` finishes the file it began on the way out)."""
    from matplotlib import animation
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle
    from tqdm import tqdm

    from corridor_rl.report import figures as pl

    env, poses = clip.env, clip.poses
    n = len(poses)
    fig = pl.new_figure(2.9, 6.4)
    ax = fig.add_subplot()
    pl.draw_corridor(env, ax)  # walls, reward area, start and the obstacles (draw_obstacles)
    (path_line,) = ax.plot([], [], color="C0", linewidth=1.0, alpha=0.85, zorder=3)
    robot = Circle((0, 0), env.robot_radius, facecolor="C0", edgecolor="black", zorder=6)
    ax.add_patch(robot)
    heading = Line2D([], [], color="#c81e1e", linewidth=1.6, zorder=7)
    ax.add_line(heading)
    ax.set_xlabel("")
    ax.set_ylabel("")
    ax.tick_params(labelsize=6)
    fig.suptitle(pl.wrap_title(clip.caption, width=52), fontsize=6.5)  # in the frame, any dpi
    title = ax.set_title("", fontsize=8)
    ending = "reached the goal" if clip.success else "did not reach the goal"

    def draw(i: int):
        x, y, h = poses[i]
        path_line.set_data(poses[: i + 1, 0], poses[: i + 1, 1])
        robot.center = (x, y)
        r = env.robot_radius * 1.6
        heading.set_data([x, x + r * math.cos(h)], [y, y + r * math.sin(h)])
        done = f", {ending}" if i == n - 1 else ""
        title.set_text(f"step {i} of {n - 1}{done}")
        return path_line, robot, heading, title

    if out.suffix == ".gif":
        writer = gif_writer(animation)(fps=fps)
    else:
        writer = animation.FFMpegWriter(fps=fps)
    draw(n - 1)  # the longest title: lay the figure out once, for every frame
    fig.canvas.draw()
    fig.set_layout_engine("none")
    show = progress and sys.stderr.isatty()
    partial = out.with_name(f".{out.stem}.partial{out.suffix}")  # the writer goes by the suffix
    try:
        # Each frame drawn once, by the writer's grab (Animation.save would draw it twice more).
        with (
            writer.saving(fig, partial, dpi=dpi),
            tqdm(total=n, desc="animate", unit="frame", disable=not show) as bar,
        ):
            for i in range(n):
                draw(i)
                writer.grab_frame()
                bar.update()
        os.replace(partial, out)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return n


def frame_ms(out: Path, fps: int) -> float:
    """How long a frame lasts: 1000 / fps, or in a GIF, which keeps whole hundredths of a
    second, the nearest of those (70 ms at --fps 15)."""
    return max(1, round(100 / fps)) * 10 if out.suffix == ".gif" else 1000 / fps


def gif_writer(animation):
    """Pillow's GIF writer with each frame's time `frame_ms`: Pillow's own asks for
    int(1000 / fps) ms, which the GIF cuts down to 60 ms at --fps 15 (8.1 s said, 7.3 played)."""

    class GifWriter(animation.PillowWriter):
        def finish(self):
            ms = frame_ms(Path(self.outfile), self.fps)
            first, *rest = self._frames
            first.save(self.outfile, save_all=True, append_images=rest, duration=ms, loop=0)

    return GifWriter


def animate_command(argv: list[str]) -> int:
    args = parse(command_parser("animate"), argv)
    return args if isinstance(args, int) else run(args)


def run(args) -> int:
    source = args.source
    try:
        if not source.exists():
            raise AnimateError(f"{source}: no such run directory or demonstration file")
        clip = (run_clip if source.is_dir() else demo_clip)(source, args.round, args.episode)
        out = args.out or clip.default_out
        check_out(out, args.force, args.fps)
        frames = animate(clip, out, args.fps, dpi=args.dpi)
    except AnimateError as ex:
        return fail(str(ex))
    ms = frame_ms(out, args.fps)
    print(f"wrote {out}: {frames} frames ({frames * ms / 1000:.1f} s, {ms:g} ms a frame)")
    return 0


def check_out(out: Path, force: bool, fps: int) -> None:
    from matplotlib import animation

    from corridor_rl.cli.demos import made_out_folder, out_refusal

    if fps < 1:
        raise AnimateError(f"--fps={fps}: must be an integer >= 1")
    if out.suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise AnimateError(f"--out {out}: MP4 needs ffmpeg, which is not installed; use .gif")
    problem = out_refusal(out, force, FORMATS) or made_out_folder(out)  # as drive and demos
    if problem:
        raise AnimateError(problem)
