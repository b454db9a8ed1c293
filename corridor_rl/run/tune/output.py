"""What a search leaves in tune.out, rewritten from the whole study after every command:
trials.csv, runs.csv, best.yaml (the best complete trial as a conf/experiment/ preset) and
Optuna's matplotlib plots."""

from __future__ import annotations

import warnings
from pathlib import Path

import pandas as pd
from omegaconf import OmegaConf
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from corridor_rl.common.checks import first_line, override_values
from corridor_rl.run.tune.config import EXPERIMENT_GROUPS, Search

STARTED = tuple(state for state in TrialState if state != TrialState.WAITING)
PLOTS = ("optimization_history", "intermediate_values", "param_importances", "slice")


def trials_table(search: Search, study) -> pd.DataFrame:
    """One row per trial that has started: its state and score, the score after each stage,
    what stopped it, the first trial of its series of retries, and its settings."""
    s, rows = search.settings, []
    for t in study.get_trials(deepcopy=False, states=STARTED):
        row = {"number": t.number, "state": t.state.name, "score": t.value}
        row["seeds"] = len({r["seed"] for r in t.user_attrs.get("runs", [])})
        timed_out, pruned = t.user_attrs.get("timed_out"), t.state == TrialState.PRUNED
        row["stopped_by"] = "time limit" if timed_out else "pruner" if pruned else ""
        row["retry_of"] = RetryHeartbeatStaleTrialCallback.retried_trial_number(t)
        row["wall_s"] = t.user_attrs.get("wall_s")
        for i, seeds in enumerate(s.stages):
            row[f"score_{seeds}_seeds"] = t.intermediate_values.get(s.reduction_factor**i)
        rows.append(row | {k: search.space[k].shown(v) for k, v in sorted(t.params.items())})
    return pd.DataFrame(rows).astype({"retry_of": "Int64"}) if rows else pd.DataFrame()


def best_preset(search: Search, trial, command: str, counts: dict[str, int]) -> str:
    """best.yaml: the trial's settings on top of the plain overrides every task shares, the
    shared group choices in its defaults list."""
    defaults, overrides, body, other = [], [], OmegaConf.create(), []
    values = override_values(search.shared_overrides)
    for text in search.shared_overrides:
        key = text.lstrip("+").partition("=")[0]
        if text.startswith("~"):
            other.append(text)
        elif key == "experiment":
            defaults.append(values[key])
        elif key in EXPERIMENT_GROUPS:
            overrides.append({f"override /{key}": values[key]})  # a mapping, as Hydra reads it
        else:
            OmegaConf.update(body, key, values[key])
    for name, value in trial.params.items():
        for key, v in search.space[name].assignments(value).items():
            OmegaConf.update(body, key, v)
    s, complete, names = search.settings, counts["COMPLETE"], ", ".join(search.tasks)
    tasks = f" over the tasks {names}" if names != "default" else ""
    queued = " (queued: tune.baseline or tune.enqueue)" if trial.user_attrs.get("queued") else ""
    header = [
        "@package _global_",
        f"Written by `{command}`:",
        f"trial {trial.number}{queued} of study '{search.study_name}' in",
        f"{search.storage}, the best of {complete} complete trial{'s' if complete != 1 else ''}",
        f"({counts['PRUNED']} pruned) on seeds {s.first_seed}-{s.first_seed + s.stages[-1] - 1}"
        f"{tasks}:",
        f"score {trial.value:.4f} = median final steps / optimum + {s.late_penalty} per seed",
        "missing the goal after the middle of training.",
        *([f"Also tuned with: {' '.join(other)}"] if other else []),
    ]
    text = "".join(f"# {line}\n" for line in header)
    if defaults or overrides:  # Hydra wants every `override` after the configs it names
        text += OmegaConf.to_yaml({"defaults": [*defaults, *overrides, "_self_"]})
    return text + OmegaConf.to_yaml(body)


def plot(study, out: Path) -> tuple[list[Path], list[str]]:
    """Optuna's matplotlib plots as PNGs; a plot that cannot be drawn yet (e.g. importances
    with fewer than two complete trials) is skipped with the reason."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ov

    written, skipped = [], []
    for name in PLOTS:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                getattr(ov, f"plot_{name}")(study)  # on a new figure, one or several axes
            plt.gcf().savefig(out / f"{name}.png", dpi=110, bbox_inches="tight")
            written.append(out / f"{name}.png")
        except Exception as ex:
            skipped.append(f"{name}: {first_line(ex)}")
            (out / f"{name}.png").unlink(missing_ok=True)  # an earlier command's, now stale
        plt.close("all")
    return written, skipped


def write_outputs(search: Search, study, command: str) -> dict:
    """Every file of tune.out, each whole or not at all; returns what was written, the counts."""
    trials = trials_table(search, study)
    runs = [
        {"trial": t.number, **r}
        for t in study.get_trials(deepcopy=False)
        for r in t.user_attrs.get("runs", [])
    ]
    states = list(trials.get("state", []))
    counts = {k: states.count(k) for k in ("COMPLETE", "PRUNED", "FAIL")}
    counts["timed_out"] = list(trials.get("stopped_by", [])).count("time limit")
    best = study.best_trial if counts["COMPLETE"] else None
    files = {
        "trials.csv": trials.to_csv(index=False),
        "runs.csv": pd.DataFrame(runs).to_csv(index=False),
    }
    if best is not None:
        files["best.yaml"] = best_preset(search, best, command, counts)
    for name, text in files.items():
        (search.out / f"{name}.tmp").write_text(text)
        (search.out / f"{name}.tmp").replace(search.out / name)
    if search.settings.plots:
        plots, skipped = plot(study, search.out)
    else:
        plots, skipped = [], []
        for name in PLOTS:  # an earlier command's would show fewer trials than trials.csv
            (search.out / f"{name}.png").unlink(missing_ok=True)
    written = [search.out / name for name in files] + plots
    return {"counts": counts, "best": best, "written": written, "skipped": skipped}
