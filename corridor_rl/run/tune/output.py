"""What a search leaves in tune.out, rewritten from the whole study after every command:
trials.csv (one row per trial), runs.csv (one row per seed run), best.yaml (the best complete
trial as a preset in the form of conf/experiment/ files) and Optuna's matplotlib plots."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import pandas as pd
from omegaconf import OmegaConf

from corridor_rl.common.checks import first_line, override_values
from corridor_rl.run.tune.config import EXPERIMENT_GROUPS, Search

PLOTS = ("optimization_history", "intermediate_values", "param_importances", "slice")


def trials_table(search: Search, study) -> pd.DataFrame:
    """One row per trial that has started, from Optuna's own table of the study."""
    attrs = ("number", "value", "state", "intermediate_values", "params", "user_attrs")
    df = study.trials_dataframe(attrs=(*attrs, "system_attrs"), multi_index=True)
    if df.empty:
        return df

    def column(group: str, key="", default=math.nan) -> pd.Series:
        return df[group, key] if (group, key) in df.columns else pd.Series(default, df.index)

    runs, state = column("user_attrs", "runs", None), column("state")
    timed_out = column("user_attrs", "timed_out", False).fillna(False).astype(bool)
    table = pd.DataFrame(
        {
            "number": column("number"),
            "state": state,
            "score": column("value"),
            "seeds": runs.map(lambda r: len({x["seed"] for x in r}) if isinstance(r, list) else 0),
            "stopped_by": (state == "PRUNED").map({True: "pruner", False: ""}),
            # RetryHeartbeatStaleTrialCallback.retried_trial_number: the first of a series
            "retry_of": column("system_attrs", "failed_trial").astype("Int64"),
            "wall_s": column("user_attrs", "wall_s"),
        }
    )
    table.loc[timed_out, "stopped_by"] = "time limit"
    rungs = {search.settings.reduction_factor**i: n for i, n in enumerate(search.settings.stages)}
    for step, seeds in rungs.items():
        table[f"score_{seeds}_seeds"] = column("intermediate_values", step)
    params = [key for group, key in df.columns if group == "params"]
    table[params] = df[[("params", key) for key in params]].to_numpy()
    return table[state != "WAITING"].reset_index(drop=True)


def runs_table(study) -> pd.DataFrame:
    trials = study.get_trials(deepcopy=False)
    return pd.DataFrame(
        [{"trial": t.number, **r} for t in trials for r in t.user_attrs.get("runs", [])]
    )


def write_csv(table: pd.DataFrame, path: Path) -> None:
    tmp = path.with_suffix(".csv.tmp")
    table.to_csv(tmp, index=False)
    tmp.replace(path)


def best_preset(search: Search, trial, command: str, counts: dict[str, int]) -> str:
    """best.yaml: the trial's settings on top of the plain overrides every task shares, the
    shared group choices in its defaults list."""
    defaults, body, other = [], OmegaConf.create(), []
    values = override_values(search.shared_overrides)
    for text in search.shared_overrides:
        key = text.lstrip("+").partition("=")[0]
        if text.startswith("~"):
            other.append(text)
        elif key == "experiment":
            defaults.append(values[key])
        elif key in EXPERIMENT_GROUPS:
            defaults.append(f"override /{key}: {values[key]}")
        else:
            OmegaConf.update(body, key, values[key])
    for name, value in trial.params.items():
        for key, v in search.space[name].assignments(value).items():
            OmegaConf.update(body, key, v)
    s = search.settings
    seeds = f"{s.first_seed}-{s.first_seed + s.stages[-1] - 1}"
    tasks = (
        f" over the tasks {', '.join(search.tasks)}" if list(search.tasks) != ["default"] else ""
    )
    queued = " (queued: tune.baseline or tune.enqueue)" if trial.user_attrs.get("queued") else ""
    complete, pruned = counts["COMPLETE"], counts["PRUNED"]
    header = [
        "@package _global_",
        f"Written by `{command}`:",
        f"trial {trial.number}{queued} of study '{search.study_name}' in",
        f"{search.storage}, the best of {complete} complete trial{'s' if complete != 1 else ''}",
        f"({pruned} pruned) on seeds {seeds}{tasks}:",
        f"score {trial.value:.4f} = median final steps / optimum + {s.late_penalty} per seed",
        "missing the goal after the middle of training.",
    ]
    if other:
        header.append(f"Also tuned with: {' '.join(other)}")
    text = "".join(f"# {line}\n" for line in header)
    if defaults:
        text += OmegaConf.to_yaml({"defaults": [*defaults, "_self_"]})
    return text + OmegaConf.to_yaml(body)


def plot(study, out: Path) -> tuple[list[Path], list[str]]:
    """Optuna's matplotlib plots as PNGs; a plot that cannot be drawn yet (e.g. importances
    with fewer than two complete trials) is skipped with the reason."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from optuna.visualization import matplotlib as ov

    written, skipped = [], []
    for name in PLOTS:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ax = getattr(ov, f"plot_{name}")(study)
            ax = ax.flat[0] if isinstance(ax, np.ndarray) else ax
            path = out / f"{name}.png"
            ax.figure.savefig(path, dpi=110, bbox_inches="tight")
            plt.close(ax.figure)
            written.append(path)
        except Exception as ex:
            skipped.append(f"{name}: {first_line(ex)}")
            plt.close("all")
    return written, skipped


def write_outputs(search: Search, study, command: str) -> dict:
    """Everything in tune.out; returns what was written and the study's counts."""
    out = search.out
    out.mkdir(parents=True, exist_ok=True)
    trials = trials_table(search, study)
    states = trials["state"] if len(trials) else pd.Series(dtype=str)
    counts = {k: int((states == k).sum()) for k in ("COMPLETE", "PRUNED", "FAIL", "RUNNING")}
    counts["timed_out"] = int((trials["stopped_by"] == "time limit").sum()) if len(trials) else 0
    write_csv(trials, out / "trials.csv")
    write_csv(runs_table(study), out / "runs.csv")
    written, best = [out / "trials.csv", out / "runs.csv"], None
    if counts["COMPLETE"]:
        best = study.best_trial
        (out / "best.yaml.tmp").write_text(best_preset(search, best, command, counts))
        (out / "best.yaml.tmp").replace(out / "best.yaml")
        written.append(out / "best.yaml")
    plots, skipped = plot(study, out)
    return {"counts": counts, "best": best, "written": written + plots, "skipped": skipped}
