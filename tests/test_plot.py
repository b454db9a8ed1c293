"""`corridor-rl plot`: grouping, the bootstrap band, the summary's numbers, the figures, and
every kind of bad input (one line on stderr, exit code 2, no traceback)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import CLI, run_cli

from corridor_rl.cli.plot import plot_command
from corridor_rl.report import analysis as an

# Long enough to learn something (the goal is reached within 12 rounds), short enough for CI.
LEARN = (
    "+experiment=smoke",
    "schedule.phase1_rounds=12",
    "schedule.phase2_rounds=4",
    "env.max_steps=1000",
    "eval.every=4",
)
BANDWIDTHS = ("0.05", "0.08")
SEEDS = (3, 7)


def train(run_dir: Path, *overrides: str) -> Path:
    run_cli("train", *LEARN, f"hydra.run.dir={run_dir}", *overrides)
    return run_dir


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> Path:
    """Two bandwidths x two seeds: four completed runs."""
    root = tmp_path_factory.mktemp("grid")
    jobs = [
        (root / f"bw{bw}" / f"seed{seed}", f"agent.bandwidth={bw}", f"seed={seed}")
        for bw in BANDWIDTHS
        for seed in SEEDS
    ]
    for job in jobs:
        train(*job)
    return root


def files_under(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_size for p in root.rglob("*") if p.is_file()}


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def plot(capsys, *args: str) -> tuple[int, str, str]:
    code = plot_command([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def bootstrap_by_hand(samples: np.ndarray) -> tuple[float, float]:
    """The percentile bootstrap of the mean, resampling with the same seeded generator."""
    rng = np.random.default_rng(an.CI_SEED)
    idx = rng.integers(0, len(samples), (an.N_RESAMPLES, len(samples)))
    means = samples[idx].mean(axis=1)
    low, high = np.quantile(means, [(1 - an.CONFIDENCE) / 2, (1 + an.CONFIDENCE) / 2])
    return float(low), float(high)


# -- grouping ---------------------------------------------------------------------------------
def test_two_settings_two_seeds_make_two_labelled_groups(grid):
    runs, warnings = an.load_runs(grid)
    groups, more = an.group_runs(runs)
    assert warnings == [] and more == []
    assert [g.label for g in groups] == [f"agent.bandwidth={bw}" for bw in BANDWIDTHS]
    assert [g.seeds for g in groups] == [list(SEEDS), list(SEEDS)]
    for group, bw in zip(groups, BANDWIDTHS, strict=True):
        assert {r.path.parent.name for r in group.runs} == {f"bw{bw}"}


def test_one_group_is_default_and_presentation_keys_do_not_split(grid):
    runs, _ = an.load_runs(grid / "bw0.05")
    shown = dataclasses.replace(runs[1], flat={**runs[1].flat, "progress": True, "resume": True})
    groups, _ = an.group_runs([runs[0], shown])
    assert [(g.label, g.seeds) for g in groups] == [("default", list(SEEDS))]


def test_a_repeated_seed_is_left_out_with_a_warning(grid):
    runs, _ = an.load_runs(grid / "bw0.05")
    twin = dataclasses.replace(runs[0], path=runs[0].path.with_name("twin"))
    groups, warnings = an.group_runs([*runs, twin])
    assert groups[0].seeds == list(SEEDS)
    assert len(warnings) == 1 and "twin" in warnings[0] and f"seed {SEEDS[0]}" in warnings[0]


# -- the confidence band ----------------------------------------------------------------------
def test_bootstrap_band_matches_a_hand_resampling():
    samples = np.array([120.0, 95.0, 300.0, 101.0, 87.0])
    low, high = an.bootstrap_ci(samples)
    assert (float(low), float(high)) == pytest.approx(bootstrap_by_hand(samples), rel=1e-12)
    assert low < samples.mean() < high
    again = an.bootstrap_ci(samples)
    assert (again[0], again[1]) == (low, high)  # seeded: the same band on every call


def test_bootstrap_band_known_properties():
    # Two seeds: a resample's mean is a, (a+b)/2 or b with chances 1/4, 1/2, 1/4, so the 2.5%
    # and 97.5% quantiles of 10,000 resamples are a and b exactly.
    low, high = an.bootstrap_ci(np.array([100.0, 140.0]))
    assert (float(low), float(high)) == (100.0, 140.0)
    low, high = an.bootstrap_ci(np.full(6, 2000.0))  # all seeds agree: no width
    assert (float(low), float(high)) == (2000.0, 2000.0)
    low, high = an.bootstrap_ci(np.array([[71.0, 80.0]]))  # one seed: no band
    assert np.isnan(low).all() and np.isnan(high).all() and low.shape == (2,)
    # Over seeds column by column: each column's band is that column's own band.
    table = np.array([[1.0, 50.0], [4.0, 70.0], [9.0, 65.0], [2.0, 90.0]])
    low, high = an.bootstrap_ci(table)
    for j in range(2):
        assert (low[j], high[j]) == pytest.approx(bootstrap_by_hand(table[:, j]), rel=1e-12)


# -- the summary ------------------------------------------------------------------------------
def expected_summary(root: Path) -> pd.DataFrame:
    """summary.csv's numbers, computed here straight from the files with pandas."""
    rows = []
    for bw in BANDWIDTHS:
        finals, firsts, episodes, late = [], [], [], 0
        for seed in SEEDS:
            run = root / f"bw{bw}" / f"seed{seed}"
            ev = pd.read_csv(run / "eval.csv")
            optimum = json.loads((run / "summary.json").read_text())["optimal_steps"]
            per_eval = ev.groupby("round")["steps"].mean()
            finals.append(per_eval.iloc[-3:].mean())
            within = per_eval[per_eval <= 1.5 * optimum]
            firsts.append(within.index[0] if len(within) else math.inf)
            episodes.append(ev)
            late += int(ev[ev["round"] > 8]["success"].all())  # 8 = half of 12 + 4 rounds
        finals = np.array(finals)
        low, high = bootstrap_by_hand(finals)
        rows.append(
            {
                "group": f"agent.bandwidth={bw}",
                "seeds": len(SEEDS),
                "final_steps": finals.mean(),
                "final_steps_low": low,
                "final_steps_high": high,
                "optimal_steps": float(optimum),
                "final_ratio": finals.mean() / optimum,
                # Two seeds: the 25%-trimmed mean trims nothing, and every resample's IQM is
                # its mean, so the IQM and its band are the mean's.
                "final_steps_iqm": finals.mean(),
                "final_steps_iqm_low": low,
                "final_steps_iqm_high": high,
                "median_ratio": np.median(finals) / optimum,
                "worst_ratio": finals.max() / optimum,
                "seeds_goal_late": late,
                "round_within_1.5x": float(np.median(firsts)),
                "seeds_within_1.5x": int(np.isfinite(firsts).sum()),
                "success_rate": pd.concat(episodes)["success"].mean(),
            }
        )
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def plotted(grid, tmp_path_factory):
    """`corridor-rl plot` on the grid, through the real console script."""
    out = tmp_path_factory.mktemp("plots") / "out"
    before = files_under(grid)
    proc = run_cli("plot", str(grid), "--out", str(out))
    return grid, out, proc, before


def test_summary_csv_matches_pandas(plotted):
    grid, out, proc, _ = plotted
    got = pd.read_csv(out / "summary.csv")
    want = expected_summary(grid)
    assert list(got.columns) == list(want.columns)
    pd.testing.assert_frame_equal(got, want, check_dtype=False, rtol=1e-9)
    assert got["success_rate"].between(0, 1).all() and (got["success_rate"] > 0).any()


def test_markdown_table_on_stdout(plotted):
    _, _, proc, _ = plotted
    lines = [line for line in proc.stdout.splitlines() if line.startswith("|")]
    assert lines[0].startswith("| group | seeds | final steps to goal (95% CI)")
    assert [line.split("|")[1].strip() for line in lines[2:]] == [
        f"agent.bandwidth={bw}" for bw in BANDWIDTHS
    ]
    assert proc.stderr == ""


# -- the figures ------------------------------------------------------------------------------
FIGURES = ("steps_to_goal", "paths", "q_map")


def test_default_png_run_writes_only_inside_out(plotted):
    grid, out, _, before = plotted
    assert files_under(grid) == before  # --out was elsewhere: nothing written under DIR
    assert sorted(p.name for p in out.iterdir()) == sorted(  # several groups: improvement.csv
        [f"{name}.png" for name in FIGURES] + ["summary.csv", "improvement.csv"]
    )
    for name in FIGURES:
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("fmt", "magic"), [("png", b"\x89PNG"), ("pdf", b"%PDF"), ("svg", b"<?xml")]
)
def test_every_figure_in_every_format(grid, tmp_path, capsys, fmt, magic):
    out = tmp_path / "figs"
    code, stdout, err = plot(capsys, grid, "--out", out, "--format", fmt)
    assert code == 0, err
    for name in FIGURES:
        data = (out / f"{name}.{fmt}").read_bytes()
        assert len(data) > 1000 and data.startswith(magic)


def test_default_out_is_dir_plots(grid, tmp_path, capsys):
    run = copy_run(grid / "bw0.05" / f"seed{SEEDS[0]}", tmp_path / "run")
    code, stdout, err = plot(capsys, run)
    assert code == 0, err
    assert {p.name for p in (run / "plots").iterdir()} >= {"steps_to_goal.png", "summary.csv"}
    assert "| default | 1 |" in stdout


def test_steps_to_goal_axes(grid):
    from corridor_rl.report import figures as plotting

    runs, _ = an.load_runs(grid)
    groups, _ = an.group_runs(runs)
    curves = {g.label: an.learning_curve(g) for g in groups}
    ax = plotting.plot_steps_to_goal(curves, optimal_steps=71, phase_switch=12, cutoff=1000)
    labels = ax.get_legend().get_texts()
    assert [t.get_text() for t in labels[:2]] == [
        f"agent.bandwidth={bw} (2 seeds)" for bw in BANDWIDTHS
    ]
    assert any("optimum (71 steps)" in t.get_text() for t in labels)
    assert any("phase two" in t.get_text() for t in labels)
    assert len(ax.collections) == 2  # one band per group
    assert ax.get_yscale() == "log"  # 1000 steps early, about 100 late
    assert "steps" in ax.get_ylabel() and "round" in ax.get_xlabel()
    one_seed = {"one": curves[groups[0].label].assign(low=np.nan, high=np.nan, seeds=1)}
    ax = plotting.plot_steps_to_goal(one_seed, optimal_steps=71)
    assert len(ax.collections) == 0  # a single seed: no band


def test_q_map_marks_where_hedger_refuses(grid):
    run = an.load_run(grid / "bw0.05" / f"seed{SEEDS[0]}")
    qmap = an.q_map(run, nx=12, ny=30)
    assert qmap.value.shape == qmap.fell_back.shape == (30, 12)
    assert np.all(qmap.value[qmap.fell_back] == run.config.agent.q_default)
    assert (~qmap.fell_back).any()  # it learned something somewhere


# -- bad input ---------------------------------------------------------------------------------
def assert_user_error(proc, *fragments: str) -> None:
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("corridor-rl: "), proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2 + 3])  # cut mid-line


def test_missing_dir(tmp_path):
    missing = tmp_path / "nope"
    assert_user_error(run_cli("plot", str(missing), check=False), str(missing), "no such")
    assert not missing.exists()


def test_no_completed_runs(tmp_path):
    (tmp_path / "empty").mkdir()
    proc = run_cli("plot", str(tmp_path / "empty"), check=False)
    assert_user_error(proc, str(tmp_path / "empty"), "no completed runs")


@pytest.mark.parametrize(
    ("damage", "file", "problem"),
    [
        ("truncate", "eval.csv", "truncated"),
        ("garble", "eval.csv", "malformed"),
        ("truncate", "paths.csv", "truncated"),
        ("empty", "eval.csv", "empty"),
        ("no_hydra", ".hydra", ".hydra/config.yaml"),
        ("garble", "summary.json", "unreadable"),
        ("garble", "hedger.npz", "unreadable"),
        ("yaml", ".hydra/config.yaml", "unreadable config"),
    ],
)
def test_one_bad_run_is_a_user_error(grid, tmp_path, capsys, damage, file, problem):
    run = copy_run(grid / "bw0.05" / f"seed{SEEDS[0]}", tmp_path / "run")
    target = run / file
    if damage == "truncate":
        truncate(target)
    elif damage == "garble":
        target.write_text("this is,not\nwhat,we wrote,at all\n")
    elif damage == "yaml":
        target.write_text("agent: [1\n")
    elif damage == "empty":
        target.write_text("")
    else:
        shutil.rmtree(target)
    code, stdout, err = plot(capsys, run)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("corridor-rl: ") and problem in lines[0]
    assert str(target if damage != "no_hydra" else run) in lines[0]
    assert not (run / "plots").exists()  # nothing written


def test_bad_run_through_the_console_script(grid, tmp_path):
    run = copy_run(grid / "bw0.05" / f"seed{SEEDS[0]}", tmp_path / "run")
    truncate(run / "eval.csv")
    assert_user_error(run_cli("plot", str(run), check=False), str(run / "eval.csv"), "truncated")


def test_incomplete_run_alone_is_an_error_and_among_good_ones_a_warning(grid, tmp_path, capsys):
    killed = copy_run(grid / "bw0.05" / f"seed{SEEDS[0]}", tmp_path / "sweep" / "killed")
    (killed / "summary.json").unlink()
    code, _, err = plot(capsys, killed)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "no completed runs" in err and "incomplete" in err and str(killed) in err
    copy_run(grid / "bw0.08", tmp_path / "sweep" / "good")
    code, stdout, err = plot(capsys, tmp_path / "sweep")
    assert code == 0
    assert err.strip().splitlines() == [
        f"corridor-rl: warning: {killed}: incomplete run (eval.csv but no summary.json, "
        "killed?); skipped"
    ]
    assert "| default | 2 |" in stdout


def test_bad_run_among_good_ones_warns_and_plots_the_rest(grid, tmp_path, capsys):
    root = tmp_path / "all"
    shutil.copytree(grid, root)
    bad = root / "bw0.08" / f"seed{SEEDS[1]}"
    truncate(bad / "eval.csv")
    shutil.rmtree(root / "bw0.05" / f"seed{SEEDS[1]}" / ".hydra")
    code, stdout, err = plot(capsys, root, "--out", tmp_path / "out")
    assert code == 0
    warnings = err.strip().splitlines()
    assert len(warnings) == 2 and all(w.startswith("corridor-rl: warning: ") for w in warnings)
    assert any(str(bad / "eval.csv") in w and "truncated" in w for w in warnings)
    assert any(".hydra" in w for w in warnings)
    summary = pd.read_csv(tmp_path / "out" / "summary.csv")
    assert summary["seeds"].tolist() == [1, 1]
    assert (tmp_path / "out" / "q_map.png").stat().st_size > 0


@pytest.mark.parametrize(
    ("args", "fragment"),
    [(["--format", "jpg"], "invalid choice"), ([], "required"), (["--bogus"], "unrecognized")],
)
def test_bad_arguments(grid, capsys, args, fragment):
    code, _, err = plot(capsys, *([grid] if args else []), *args)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and fragment in lines[0]
    assert lines[0].startswith("corridor-rl: plot: ")


def test_out_that_is_a_file(grid, tmp_path, capsys):
    (tmp_path / "taken").write_text("")
    code, _, err = plot(capsys, grid, "--out", tmp_path / "taken")
    assert code == 2 and "not a directory" in err and str(tmp_path / "taken") in err


# -- naming groups, several sweeps, env_steps -------------------------------------------------
def test_fewest_keys_that_tell_groups_apart_by_hand():
    configs = [{"a": 1, "b": 1, "c": 1}, {"a": 1, "b": 2, "c": 1}, {"a": 2, "b": 1, "c": 2}]
    # no single key tells all three apart (b: the 1st and 3rd agree; a and c: the 1st and 2nd)
    assert an.fewest_keys(configs) == ["a", "b"]
    assert an.group_labels(configs, [None] * 3) == ["a=1, b=1", "a=1, b=2", "a=2, b=1"]


def test_groups_are_named_by_what_they_were_told():
    told = [("+sweep=ablation", "agent.ivh=True"), ("+sweep=ablation", "agent.ivh=False")]
    configs = [{"agent.ivh": True, "x": 1}, {"agent.ivh": False, "x": 2}]
    assert an.group_labels(configs, told) == ["agent.ivh=True", "agent.ivh=False"]
    # told the same (equivalent overrides): the keys name them instead
    assert an.group_labels(configs, [told[0], told[0]]) == ["agent.ivh=true", "agent.ivh=false"]


def test_several_sweeps_one_panel_each_and_env_steps(grid, tmp_path, capsys):
    root = tmp_path / "outputs"
    for sweep, bw in (("first", BANDWIDTHS[0]), ("second", BANDWIDTHS[1])):
        shutil.copytree(grid / f"bw{bw}", root / sweep)
        (root / sweep / "multirun.yaml").write_text("hydra: {}\n")
    old = root / "second" / f"seed{SEEDS[0]}" / "eval.csv"  # a run made before env_steps
    new_text = old.read_text()
    old.write_text("".join(line.rsplit(",", 1)[0] + "\n" for line in new_text.splitlines()))
    code, stdout, err = plot(capsys, root, "--out", tmp_path / "out", "--x", "env_steps")
    assert code == 0, err
    rows = [line.split("|")[1].strip() for line in stdout.splitlines() if line.startswith("| ")]
    assert rows[1:] == ["first", "second"]  # one group per sweep: named by its sweep
    from PIL import Image

    width, height = Image.open(tmp_path / "out" / "steps_to_goal.png").size
    assert width > 1.5 * height  # two panels side by side
    runs, _ = an.load_runs(root)
    by_path = {r.path: r for r in runs}
    from_train = an.env_steps_of(by_path[old.parent])  # summed from train.csv
    assert from_train.tolist() == [
        int(line.rsplit(",", 1)[1]) for line in new_text.splitlines()[1:]
    ]


def test_runs_outside_any_sweep_are_named_by_their_folder(grid, tmp_path, capsys):
    """`plot outputs/` over outputs/sweeps/... and single runs in outputs/runs/DATE/TIME: the
    single runs are one group named `runs` (their common folder), in the table, the panel's
    title and a duplicate seed's warning; never ".", as before."""
    root = tmp_path / "outputs"
    shutil.copytree(grid / f"bw{BANDWIDTHS[0]}", root / "sweeps" / "first")
    (root / "sweeps" / "first" / "multirun.yaml").write_text("hydra: {}\n")
    single = grid / f"bw{BANDWIDTHS[1]}"
    shutil.copytree(single / f"seed{SEEDS[0]}", root / "runs" / "day1" / "10-00-00")
    shutil.copytree(single / f"seed{SEEDS[1]}", root / "runs" / "day2" / "10-00-00")
    shutil.copytree(single / f"seed{SEEDS[1]}", root / "runs" / "day2" / "11-00-00")  # again
    code, stdout, err = plot(capsys, root, "--out", tmp_path / "out")
    assert code == 0, err
    rows = [line.split("|")[1].strip() for line in stdout.splitlines() if line.startswith("| ")]
    assert rows[1:] == ["runs", "sweeps/first"]
    assert f"seed {SEEDS[1]} again in group runs (first: " in err
    runs, _ = an.load_runs(root)
    outside = [r for r in runs if "runs" in r.path.parts[len(root.parts) :]]
    assert an.outside_sweeps_name(outside, root) == "runs"
    assert an.outside_sweeps_name(outside[:1], root) == outside[0].path.relative_to(root).as_posix()
    moved = tmp_path / "flat"  # single runs straight under the folder plotted
    shutil.copytree(single / f"seed{SEEDS[0]}", moved / "a")
    shutil.copytree(single / f"seed{SEEDS[1]}", moved / "b")
    flat, _ = an.load_runs(moved)
    assert an.outside_sweeps_name(flat, moved) == an.OUTSIDE_SWEEPS


def test_groups_of_other_optima_or_cut_offs_draw_each_in_its_colour():
    """One legend entry for the optima (or cut-offs) of groups that differ, each group's line
    in its colour: naming each line's groups made a legend wider than the figure."""
    from corridor_rl.report.figures import plot_steps_to_goal

    curve = pd.DataFrame({"round": [0, 5], "mean": [500.0, 100.0], "low": np.nan,
                          "high": np.nan, "seeds": 1})  # fmt: skip
    ax = plot_steps_to_goal({"env=default": curve, "env=pillar": curve}, optimal_steps=[71, 72])
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "optimum (71, 72 steps), the shortest path: in each group's colour" in texts
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert sorted((line.get_ydata()[0], line.get_color()) for line in dashed) == [
        (71, "C0"), (72, "C1")]  # fmt: skip
    ax = plot_steps_to_goal({"a": curve, "b": curve}, optimal_steps=[71, 71], cutoff=[300, 2000])
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "optimum (71 steps), the shortest path" in texts
    assert "episode cut off (300, 2000 steps, goal not reached): in each group's colour" in texts
    dotted = sorted(line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == ":")
    assert dotted == [300, 2000]
    # two of three groups share 71: their line in black, not in the last one's colour
    ax = plot_steps_to_goal({"a": curve, "b": curve, "c": curve}, optimal_steps=[71, 71, 72])
    dashed = {(line.get_ydata()[0], line.get_color()) for line in ax.get_lines()
              if line.get_linestyle() == "--"}  # fmt: skip
    assert dashed == {(71, "black"), (72, "C2")}


def test_plot_into_a_pipe_whose_reader_left_is_no_error(grid, tmp_path):
    """`corridor-rl plot DIR | head`: the reader is gone before the table; exit 0, nothing on
    stderr (cli/main.py, for every subcommand)."""
    proc = subprocess.Popen(
        [*CLI, "plot", str(grid), "--out", str(tmp_path / "out")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONHASHSEED": "0"},
    )  # fmt: skip
    proc.stdout.close()
    assert proc.wait(timeout=300) == 0
    assert proc.stderr.read() == b""
    assert (tmp_path / "out" / "steps_to_goal.png").is_file()


# -- re-plotting, the phase marker against env_steps, no Q map --------------------------------
def test_replot_into_the_same_out_leaves_no_stale_file(plotted, tmp_path, capsys):
    """A one-group plot into an --out that holds a two-group plot's files: improvement.csv and
    the other format's figures (plot's own names) go; a file of the user's stays."""
    grid, first, _, _ = plotted
    out = shutil.copytree(first, tmp_path / "out")
    (out / "notes.txt").write_text("mine")
    code, _, err = plot(capsys, grid / "bw0.05", "--out", out, "--format", "svg")
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{name}.svg" for name in FIGURES] + ["summary.csv", "notes.txt"]
    )


def test_env_steps_marks_where_phase_two_starts(grid):
    """Against env_steps the marker stands where a group's round-12 point does: the mean over
    seeds of the transitions taken by the end of phase one (eval.csv's env_steps there). The
    same teacher drives phase one in both groups: one grey line; with seed 3 alone in the
    second group they differ: one line per group, in its colour."""
    from corridor_rl.cli.plot import steps_to_goal

    runs, _ = an.load_runs(grid)
    groups, _ = an.group_runs(runs)

    def at_round_12(bw, seeds) -> float:
        ev = [pd.read_csv(grid / f"bw{bw}" / f"seed{s}" / "eval.csv") for s in seeds]
        return float(np.mean([e.loc[e["round"] == 12, "env_steps"].iloc[0] for e in ev]))

    def markers(groups) -> tuple[list, list]:
        ax = steps_to_goal(groups, "env_steps")
        lines = [line for line in ax.get_lines() if line.get_linestyle() == "-."]
        labels = [t.get_text() for t in ax.get_legend().get_texts() if "phase two" in t.get_text()]
        return sorted((line.get_xdata()[0], line.get_color()) for line in lines), labels

    both = at_round_12(BANDWIDTHS[0], SEEDS)
    assert both == at_round_12(BANDWIDTHS[1], SEEDS)
    lines, labels = markers(groups)
    assert lines == [(pytest.approx(both), "0.35")]
    assert labels == [f"phase two starts (learned control after {both:,.0f} steps)"]
    one_seed = dataclasses.replace(groups[1], runs=groups[1].runs[:1])
    lines, labels = markers([groups[0], one_seed])
    assert lines == [(pytest.approx(both), "C0"), (at_round_12(BANDWIDTHS[1], SEEDS[:1]), "C1")]
    assert labels == ["phase two starts (each group's line in its colour)"]


def test_no_hedger_group_no_q_map_and_one_line_why(grid, tmp_path, capsys):
    """A controller's group first: the Q map is the HEDGER group's; a controller alone has no
    value to map, and one line says so (and the Q map of an earlier plot there goes)."""
    mixed = tmp_path / "mixed"
    train(mixed / "controller", "agent=controller", "agent.controller=scripted")
    copy_run(grid / "bw0.05" / f"seed{SEEDS[0]}", mixed / "hedger")
    out = tmp_path / "out"
    code, stdout, err = plot(capsys, mixed, "--out", out)
    assert code == 0 and err == "", err
    assert (out / "q_map.png").is_file()
    code, stdout, err = plot(capsys, mixed / "controller", "--out", out)
    assert code == 0
    assert err.strip().splitlines() == [
        "corridor-rl: warning: no Q map: it maps HEDGER's learned values, and no group here is "
        "agent=hedger (agent=controller)"
    ]
    assert not (out / "q_map.png").exists() and (out / "paths.png").is_file()
