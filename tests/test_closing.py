"""A run that ends says so: one line for a run (its final steps against summary.json), a table
for a sweep (the one `corridor-rl plot` prints), nothing with progress=false."""

from __future__ import annotations

import json

from helpers import run_cli

SHORT = ["+experiment=smoke", "progress=true"]  # smoke is quiet by default; ask for the line


def test_a_run_ends_with_its_final_steps_and_the_plot_command(tmp_path):
    out = tmp_path / "run"
    proc = run_cli("train", *SHORT, f"hydra.run.dir={out}", new_process=True)  # end to end
    summary = json.loads((out / "summary.json").read_text())
    ratio = summary["final_steps"] / summary["optimal_steps"]
    line = proc.stdout.strip().splitlines()[-1]
    assert line == (
        f"corridor-rl: final steps to goal {summary['final_steps']:.1f} ({ratio:.2f}× the "
        f"optimum {summary['optimal_steps']:g}); run in {out}; draw it with: "
        f"corridor-rl plot {out}"
    )


def test_a_sweep_ends_with_the_table_plot_would_show(tmp_path):
    out = tmp_path / "sweep"
    proc = run_cli("train", "-m", *SHORT, "seed=0,1", f"hydra.sweep.dir={out}")
    plot = run_cli("plot", str(out), "--out", str(tmp_path / "plots"), new_process=True)
    table = [line for line in plot.stdout.splitlines() if line.startswith("|")]
    assert len(table) == 3  # header, rule, one group of two seeds
    assert "\n".join(table) in proc.stdout
    assert proc.stdout.strip().endswith(f"2 runs in {out}; draw them with: corridor-rl plot {out}")


def test_progress_false_keeps_a_script_quiet(tmp_path):
    proc = run_cli("train", "+experiment=smoke", "progress=false", f"hydra.run.dir={tmp_path}/r")
    assert "corridor-rl:" not in proc.stdout + proc.stderr
