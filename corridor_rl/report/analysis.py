"""Reading finished runs and aggregating them over seeds, for `corridor-rl plot`.

A run is a directory with `summary.json` (written last, so its presence means the run
completed), `.hydra/config.yaml`, `eval.csv`, `paths.csv` and `hedger.npz` (docs/design.md §5).
Runs whose configs differ only in `seed` form a group; a group's statistics are over seeds, with
95% percentile-bootstrap intervals from an explicitly seeded generator, so the same runs give the
same bands on every call.

Every problem with the input is a `PlotError` whose message is one line naming the path.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import re
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException
from scipy import stats

from corridor_rl.common.checks import ConfigError, is_number, one_line
from corridor_rl.common.schema import (
    EVAL_COLUMNS,
    EVAL_COLUMNS_BEFORE_ENV_STEPS,
    PATH_COLUMNS,
    final_steps,
    reached_goal_late,
)
from corridor_rl.common.signals import held
from corridor_rl.run import files
from corridor_rl.run.config import PRESENTATION_KEYS, TrainConfig, structured
from corridor_rl.run.files import load_agent
from corridor_rl.sim.env import CorridorEnv, optimal_steps
from corridor_rl.sim.obstacles import hits_obstacle

NOT_GROUPED = ("seed", *PRESENTATION_KEYS)  # keys that never split runs into groups
SWEEP_FILE = "multirun.yaml"  # Hydra writes it in a sweep's folder: its runs are one sweep
CONFIDENCE = 0.95
N_RESAMPLES = 10_000
CI_SEED = 0  # the bootstrap's own seed: the same band on every call
NEAR_OPTIMAL = 1.5  # "learned" once steps to goal falls within this factor of the optimum


class PlotError(Exception):
    """Input that cannot be plotted; the message is one line, fit to show a user as is."""


class RunError(PlotError):
    """One run directory that cannot be read."""

    def __init__(self, path: Path, problem: str):
        self.path, self.problem = Path(path), problem
        super().__init__(f"{path}: {problem}")


@dataclass
class Run:
    path: Path
    config: TrainConfig
    flat: dict  # the config as dotted keys (agent.bandwidth, ...), types normalised
    summary: dict
    eval: pd.DataFrame  # eval.csv (env_steps added from train.csv for runs made before it)
    told: tuple[str, ...] | None = None  # its overrides (.hydra/overrides.yaml) but the seed's

    @property
    def seed(self) -> int:
        return self.config.seed

    @property
    def optimal_steps(self) -> float:
        return float(self.summary["optimal_steps"])


@dataclass
class Group:
    """Runs whose configs differ only in `seed`, sorted by seed."""

    label: str
    runs: list[Run]
    sweep: str = ""  # the folder of its sweep, relative to the folder plotted ("" for itself)
    local: str = ""  # its label among its own sweep's groups, when `label` names the sweep too

    @property
    def config(self) -> TrainConfig:
        return self.runs[0].config

    @property
    def seeds(self) -> list[int]:
        return [r.seed for r in self.runs]

    @property
    def optimal_steps(self) -> float:
        return self.runs[0].optimal_steps


# -- finding and reading runs -----------------------------------------------------------------
def find_run_dirs(root: Path) -> tuple[list[Path], list[Path]]:
    """(completed, incomplete) run directories at any depth under root: completed ones hold
    summary.json; incomplete ones (killed runs) have eval.csv but no summary.json."""
    completed = sorted(p.parent for p in root.rglob(files.SUMMARY) if p.is_file())
    done = set(completed)
    incomplete = sorted(
        p.parent for p in root.rglob("eval.csv") if p.is_file() and p.parent not in done
    )
    return completed, incomplete


def load_runs(root: Path) -> tuple[list[Run], list[str]]:
    """Every completed run under root, and a warning per directory skipped.

    Raises PlotError when nothing can be plotted: root missing, no completed run, none readable.
    """
    root = Path(root)
    if not root.exists():
        raise PlotError(f"{root}: no such directory")
    if not root.is_dir():
        raise PlotError(f"{root}: not a directory")
    completed, incomplete = find_run_dirs(root)
    warnings = [
        f"{p}: incomplete run (eval.csv but no summary.json, killed?); skipped" for p in incomplete
    ]
    if not completed:
        found = ""
        if incomplete:
            found = f"; {len(incomplete)} incomplete (no summary.json), e.g. {incomplete[0]}"
        raise PlotError(
            f"{root}: no completed runs (directories with summary.json) under it{found}"
        )
    from tqdm import tqdm

    runs, errors = [], []
    # A bar on a terminal once reading takes a second (the study's folder: hundreds of runs).
    bar = tqdm(
        completed, desc="reading runs", unit="run", delay=1.0, disable=not sys.stderr.isatty()
    )
    for path in bar:
        try:
            runs.append(load_run(path))
        except RunError as ex:
            errors.append(ex)
    if not runs:
        if len(errors) == 1:
            raise errors[0]
        raise PlotError(
            f"{root}: none of the {len(errors)} completed runs is readable; first: {errors[0]}"
        )
    warnings += [f"{ex}; skipped" for ex in errors]
    return runs, warnings


def load_run(path: Path) -> Run:
    """Read and check one completed run; any problem is a RunError naming the file."""
    path = Path(path)
    config_path = path / ".hydra" / "config.yaml"
    if not config_path.is_file():
        if (path / "multirun.yaml").is_file():
            raise RunError(path, "a sweep, not one run: give one of its runs, e.g. its 0/")
        raise RunError(path, "no .hydra/config.yaml, so not a run written by `corridor-rl train`")
    config, flat = read_config(config_path)
    summary = read_summary(path / files.SUMMARY, config)
    eval_df = read_eval(path / "eval.csv", config)
    # paths.csv and hedger.npz are read (and checked) only for the figures that show them.
    return Run(path, config, flat, summary, eval_df, read_told(path / ".hydra" / "overrides.yaml"))


def read_told(path: Path) -> tuple[str, ...] | None:
    """The overrides a run was given, without those that never split groups (seed, progress,
    resume, Hydra's own); None when the file is missing or unreadable (the label then comes
    from the config)."""
    try:
        told = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    if not isinstance(told, list) or not all(isinstance(o, str) for o in told):
        return None
    return tuple(o for o in told if override_key(o) not in NOT_GROUPED and not hydra_override(o))


def override_key(override: str) -> str:
    return override.lstrip("+~").partition("=")[0]


def hydra_override(override: str) -> bool:
    return override_key(override).startswith(("hydra.", "hydra/"))


SEED_LINE = re.compile(r"^seed: (\d+)\n", re.MULTILINE)
_CHECKED: dict[str, tuple[TrainConfig, dict]] = {}  # config text without its seed -> its reading


def read_config(path: Path) -> tuple[TrainConfig, dict]:
    """The run's config, checked against the schema. Runs of one group differ only in their
    `seed:` line, so each other text is checked once and its seeds share that reading."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as ex:
        raise RunError(path, f"unreadable config ({one_line(ex)})") from None
    seeds = SEED_LINE.findall(text)
    key = SEED_LINE.sub("", text) if len(seeds) == 1 else None
    if key is not None and key in _CHECKED:
        config, flat = _CHECKED[key]
        seed = int(seeds[0])
        return dataclasses.replace(config, seed=seed), {**flat, "seed": seed}
    config, flat = _read_config(path)
    if key is not None and config.seed == int(seeds[0]):
        _CHECKED[key] = config, flat
    return config, flat


def _read_config(path: Path) -> tuple[TrainConfig, dict]:
    try:
        loaded = OmegaConf.load(path)
        merged = structured(loaded)
        config = OmegaConf.to_object(merged)
        plain = OmegaConf.to_container(merged, resolve=True)
    except ConfigError as ex:
        raise RunError(path, f"bad setting {ex}") from None
    except (OmegaConfBaseException, yaml.YAMLError, OSError, ValueError, TypeError) as ex:
        raise RunError(path, f"unreadable config ({one_line(ex)})") from None
    return config, flatten(plain)


def read_summary(path: Path, config: TrainConfig) -> dict:
    if not path.exists():  # written last: a run stopped before its end has none
        raise RunError(path, "missing: the run did not complete (interrupted, or still running)")
    try:
        summary = files.read_summary(path)
    except files.RunFileError as ex:
        raise RunError(path, str(ex)) from None
    if "optimal_steps" not in summary:  # older runs: the same number, from the config
        geometry = CorridorEnv.from_config(config.env).geometry
        summary["optimal_steps"] = optimal_steps(geometry, config.env.start_y, config.env.start_x)
    value = summary["optimal_steps"]
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise RunError(path, f"optimal_steps={value!r}: must be a number > 0")
    return summary


def read_csv(
    path: Path, columns: tuple[str, ...], older: tuple[tuple[str, ...], ...] = ()
) -> pd.DataFrame:
    """A results CSV with exactly these columns (or those of an `older` version of the file),
    all numeric and complete."""
    if not path.is_file():
        raise RunError(path, "missing")
    try:
        df = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise RunError(path, "empty file (no header)") from None
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as ex:
        raise RunError(path, f"malformed CSV ({one_line(ex)})") from None
    except OSError as ex:
        raise RunError(path, f"unreadable ({one_line(ex)})") from None
    if tuple(df.columns) in older:
        columns = tuple(df.columns)
    if tuple(df.columns) != columns:
        raise RunError(
            path,
            f"malformed CSV: columns {','.join(map(str, df.columns))}, "
            f"expected {','.join(columns)}",
        )
    if df.empty:
        raise RunError(path, "no rows")
    for column in columns:
        if not pd.api.types.is_numeric_dtype(df[column]):
            bad = pd.to_numeric(df[column], errors="coerce").isna() & df[column].notna()
            line = int(np.flatnonzero(bad.to_numpy())[0]) + 2 if bad.any() else "?"
            raise RunError(path, f"malformed CSV: non-numeric {column!r} on line {line}")
    missing = df.isna().any(axis=1).to_numpy()
    if missing.any():
        line = int(np.flatnonzero(missing)[0]) + 2
        raise RunError(path, f"truncated or malformed: missing values on line {line}")
    return df


def read_eval(path: Path, config: TrainConfig) -> pd.DataFrame:
    df = read_csv(path, EVAL_COLUMNS, older=(EVAL_COLUMNS_BEFORE_ENV_STEPS,))
    if (df["steps"] < 1).any() or not df["success"].isin((0, 1)).all():
        raise RunError(path, "malformed: steps must be >= 1 and success 0 or 1")
    per_round = df.groupby("round")["episode"].count()
    total, episodes = config.schedule.total, config.eval.episodes
    last = per_round.index.max()
    early = config.schedule.stops_early and last < total  # a budget that ended early
    if (last != total and not early) or (per_round != episodes).any():
        raise RunError(
            path,
            f"truncated: {len(df)} rows up to round {per_round.index.max()}, expected "
            f"{episodes} rows per evaluation, up to round {total}",
        )
    return df


def read_paths(path: Path, eval_df: pd.DataFrame) -> pd.DataFrame:
    """paths.csv: each recorded evaluation episode has one pose per step, plus the start."""
    df = read_csv(path, PATH_COLUMNS)
    recorded = df.groupby(["round", "episode"]).size()
    steps = eval_df.set_index(["round", "episode"])["steps"]
    expected = steps.reindex(recorded.index) + 1
    if expected.isna().any() or (recorded != expected).any():
        bad = recorded.index[(expected.isna() | (recorded != expected)).to_numpy()][0]
        raise RunError(
            path,
            f"truncated or malformed: round {bad[0]}, episode {bad[1]} does not match eval.csv",
        )
    return df


def read_agent_data(path: Path) -> dict[str, np.ndarray]:
    """hedger.npz, checked: what `run.files.load_agent` needs, and nothing it would reject."""
    if not path.is_file():
        raise RunError(path, "missing")
    if not zipfile.is_zipfile(path):
        raise RunError(path, "unreadable (not a .npz archive: truncated or overwritten?)")
    try:
        with np.load(path) as data:
            arrays = {k: np.asarray(data[k]) for k in ("points", "values", "reward_range")}
    except KeyError as ex:
        raise RunError(path, f"malformed: no array {ex}") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as ex:
        raise RunError(path, f"unreadable ({one_line(ex)})") from None
    points, values = arrays["points"], arrays["values"]
    ok = (
        points.ndim == 2
        and points.shape[1] == 4
        and values.shape == (len(points),)
        and arrays["reward_range"].shape == (2,)
        and np.all(np.isfinite(points))
        and np.all((points >= 0) & (points <= 1))
        and np.all(np.isfinite(values))
    )
    if not ok:
        raise RunError(path, "malformed: points must be n x 4 in [0, 1] with n finite values")
    return arrays


def load_paths(run: Run) -> pd.DataFrame:
    return read_paths(run.path / "paths.csv", run.eval)


def env_steps_of(run: Run) -> pd.Series:
    """eval.csv's env_steps (the training transitions before each evaluation); for a run made
    before that column, the same numbers from train.csv: the steps of every round up to it."""
    if "env_steps" in run.eval.columns:
        return run.eval["env_steps"]
    path = run.path / "train.csv"
    steps = steps_by_round(run, "env_steps, which this eval.csv lacks").reindex(
        run.eval["round"].to_numpy()
    )
    if steps.isna().any():
        raise RunError(path, "truncated: it lacks a round that eval.csv evaluated")
    return pd.Series(steps.to_numpy(dtype=np.int64), index=run.eval.index, name="env_steps")


def steps_by_round(run: Run, needed_for: str) -> pd.Series:
    """train.csv's training transitions taken by the end of each round (round 0: none)."""
    path = run.path / "train.csv"
    if not path.is_file():
        raise RunError(path, f"missing (needed for {needed_for})")
    try:
        train = pd.read_csv(path, usecols=["round", "steps"])
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as ex:
        raise RunError(path, f"malformed CSV ({one_line(ex)})") from None
    before = train.set_index("round")["steps"].sort_index().cumsum()
    before.loc[0] = 0
    return before


def env_steps_after(run: Run, round_: int) -> int | None:
    """The training transitions taken by the end of `round_` (Figure 4 marks phase two's start
    there against env_steps): eval.csv's env_steps when that round was evaluated, as usual,
    else train.csv's; None for a run that stopped before it."""
    evaluated = run.eval["round"] == round_
    if evaluated.any():
        return int(env_steps_of(run)[evaluated].iloc[0])
    before = steps_by_round(run, f"the env_steps of round {round_}, which eval.csv lacks")
    return int(before[round_]) if round_ in before.index else None


def check_agent_data(run: Run) -> None:
    """hedger.npz of a run whose learned values are drawn, checked first (one line if bad)."""
    read_agent_data(run.path / "hedger.npz")


def load_run_agent(run: Run):
    """The run's learned Hedger, rebuilt from hedger.npz."""
    return load_agent(run.path, run.config)


# -- grouping ---------------------------------------------------------------------------------
def flatten(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def as_override(value) -> str:
    """A config value as one would type it in a Hydra override."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):  # env.obstacles (grouped as tuples): [[150,400,50]]
        return "[" + ",".join(f"{v:g}" if is_number(v) else as_override(v) for v in value) + "]"
    return str(value)


def _hashable(value):
    """Lists (env.obstacles) as tuples, so that a config can key a dict."""
    return tuple(map(_hashable, value)) if isinstance(value, list | tuple) else value


def _sort_key(values: tuple) -> tuple:
    return tuple((0, v, "") if isinstance(v, int | float) else (1, 0, str(v)) for v in values)


def group_runs(runs: list[Run], within: str | None = None) -> tuple[list[Group], list[str]]:
    """Runs grouped by their config without `seed` (and `progress`, `resume`), each labelled
    by `group_labels`, or `default` for one group. A second run with a seed already in its
    group is left out, with a warning that names the group as plot shows it (in the sweep
    `within`, when the folder holds several)."""
    by_config: dict[tuple, list[Run]] = {}
    for run in sorted(runs, key=lambda r: (r.seed, str(r.path))):
        key = tuple(sorted((k, _hashable(v)) for k, v in run.flat.items() if k not in NOT_GROUPED))
        by_config.setdefault(key, []).append(run)
    configs = [dict(k) for k in by_config]
    told = [_told_by_all(members) for members in by_config.values()]
    labels = group_labels(configs, told)
    differing = differing_keys(configs)
    groups, warnings = [], []
    for label, members in zip(labels, by_config.values(), strict=True):
        kept, seen = [], {}
        for run in members:
            if run.seed in seen:
                warnings.append(
                    f"{run.path}: seed {run.seed} again in group "
                    f"{label if within is None else in_sweep(within, label)} (first: "
                    f"{seen[run.seed]}); skipped"
                )
                continue
            seen[run.seed] = run.path
            kept.append(run)
        groups.append(Group(label, kept))
    groups.sort(key=lambda g: _sort_key(tuple(g.runs[0].flat.get(k) for k in differing)))
    return groups, warnings


def _told_by_all(members: list[Run]) -> tuple[str, ...] | None:
    """The overrides every run of a group was given, if they were all given the same."""
    told = {run.told for run in members}
    return told.pop() if len(told) == 1 else None


MISSING = "(unset)"


def differing_keys(configs: list[dict]) -> list[str]:
    keys = sorted(set().union(*configs)) if configs else []
    return [k for k in keys if len({repr(c.get(k, MISSING)) for c in configs}) > 1]


def group_labels(configs: list[dict], told: list[tuple[str, ...] | None]) -> list[str]:
    """A short name per group: the overrides its runs were given, without those every group
    shares (`+sweep=ablation agent.ivh=False`), when they tell the groups apart; otherwise the
    fewest config keys that do (`agent.bandwidth=0.05`)."""
    if len(configs) == 1:
        return ["default"]
    if all(t is not None for t in told):
        common = set.intersection(*(set(t) for t in told))
        labels = [" ".join(o for o in t if o not in common) for t in told]
        if all(labels) and len(set(labels)) == len(labels):
            return labels
    keys = fewest_keys(configs)
    return [", ".join(f"{k}={as_override(c.get(k, MISSING))}" for k in keys) for c in configs]


def fewest_keys(configs: list[dict]) -> list[str]:
    """Keys whose values tell every pair of configs apart, chosen greedily (each time the key
    that separates the most pairs not yet told apart), in the order of the config's keys."""
    differing = differing_keys(configs)
    values = {k: [repr(c.get(k, MISSING)) for c in configs] for k in differing}
    pairs = {(i, j) for i in range(len(configs)) for j in range(i + 1, len(configs))}
    chosen = []
    # a tie goes to a key that names what a group is (agent.name, teacher.name), then config order
    candidates = sorted(differing, key=lambda k: not k.endswith(".name"))
    while pairs:
        key = max(candidates, key=lambda k: sum(values[k][i] != values[k][j] for i, j in pairs))
        chosen.append(key)
        pairs = {(i, j) for i, j in pairs if values[key][i] == values[key][j]}
    return [k for k in differing if k in chosen]


def sweep_of(run: Run, root: Path) -> str:
    """The folder of the sweep a run belongs to (the nearest one holding multirun.yaml), as a
    path relative to `root`; "" for runs outside any sweep under root."""
    root = Path(root)
    for folder in run.path.parents:
        if folder == root or root not in folder.parents:
            break
        if (folder / SWEEP_FILE).is_file():
            return folder.relative_to(root).as_posix()
    return ""


OUTSIDE_SWEEPS = "runs outside any sweep"


def outside_sweeps_name(runs: list[Run], root: Path) -> str:
    """What names the runs under `root` that belong to no sweep: their nearest common folder
    (`runs` for outputs/runs/DATE/TIME), the run's own folder for one run, or OUTSIDE_SWEEPS
    where that is `root` itself."""
    common = Path(os.path.commonpath([run.path for run in runs])).relative_to(Path(root))
    return OUTSIDE_SWEEPS if common == Path() else common.as_posix()


def group_by_sweep(runs: list[Run], root: Path) -> tuple[list[Group], list[str]]:
    """Runs grouped within each sweep under `root`, each group labelled among its sweep's, and
    named `SWEEP: label` when the folder holds several sweeps (the runs outside any sweep
    named by `outside_sweeps_name`)."""
    by_sweep: dict[str, list[Run]] = {}
    for run in runs:
        by_sweep.setdefault(sweep_of(run, root), []).append(run)
    if len(by_sweep) == 1:
        groups, warnings = group_runs(runs)
        for group in groups:
            group.sweep = next(iter(by_sweep))
        return groups, warnings
    groups, warnings = [], []
    for sweep in sorted(by_sweep):
        name = sweep or outside_sweeps_name(by_sweep[sweep], root)
        found, more = group_runs(by_sweep[sweep], within=name)
        for group in found:
            group.sweep = name
            told = _told_by_all(group.runs) if len(found) == 1 else None
            group.local = " ".join(told) if told else group.label  # a lone group: what it was told
            group.label = in_sweep(name, group.label)
        groups += found
        warnings += more
    return groups, warnings


def in_sweep(sweep: str, label: str) -> str:
    """A group's name among several sweeps: the sweep alone for its only group."""
    return sweep if label == "default" else f"{sweep}: {label}"


# -- statistics -------------------------------------------------------------------------------
def bootstrap_ci(
    samples,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = CI_SEED,
) -> tuple[np.ndarray, np.ndarray]:
    """The percentile-bootstrap interval of the mean over axis 0 (seeds), from a generator
    seeded with `seed`, so the same samples give the same interval every time. With fewer than
    two samples there is no interval: NaN."""
    samples = np.asarray(samples, dtype=np.float64)
    if samples.shape[0] < 2:
        nan = np.full(samples.shape[1:], np.nan)
        return nan, nan.copy()
    result = stats.bootstrap(
        (samples,),
        np.mean,
        axis=0,
        vectorized=True,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        **_seeding(seed),
    )
    return np.asarray(result.confidence_interval.low), np.asarray(result.confidence_interval.high)


_BOOTSTRAP_PARAMS = inspect.signature(stats.bootstrap).parameters


def _seeding(seed: int) -> dict:
    """stats.bootstrap's generator argument: `rng` in scipy >= 1.15, `random_state` before."""
    rng = np.random.default_rng(seed)
    return {"rng": rng} if "rng" in _BOOTSTRAP_PARAMS else {"random_state": rng}


def iqm(samples, axis: int = -1) -> np.ndarray:
    """The interquartile mean (rliable's IQM, Agarwal et al. 2021): the mean of the middle
    half, i.e. the 25%-trimmed mean."""
    return stats.trim_mean(samples, 0.25, axis=axis)


def iqm_ci(samples, confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES,
           seed: int = CI_SEED) -> tuple[float, float]:  # fmt: skip
    """The percentile-bootstrap interval of the IQM of 1-D samples, from a seeded generator."""
    samples = np.asarray(samples, dtype=np.float64)
    if len(samples) < 2:
        return math.nan, math.nan
    result = stats.bootstrap(
        (samples,),
        iqm,
        vectorized=True,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        **_seeding(seed),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def probability_of_improvement(x, y) -> float:
    """P(X < Y) + ½·P(X = Y) over all pairs of seeds: how likely a run of X needs fewer steps
    than a run of Y (rliable's probability of improvement, with fewer steps the better score).
    Mann-Whitney's U of (y, x) counts exactly those pairs."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    u = stats.mannwhitneyu(y, x, alternative="two-sided").statistic
    return float(u) / (len(x) * len(y))


def _pairwise_improvement(x, y, axis=-1):
    """probability_of_improvement over the last axis, for many resamples at once: counts of
    the pairs (no array of halves), the same floats as their mean."""
    x, y = np.moveaxis(x, axis, -1), np.moveaxis(y, axis, -1)
    diff = y[..., None, :] - x[..., :, None]
    fewer = np.count_nonzero(diff > 0, axis=(-2, -1))
    ties = np.count_nonzero(diff == 0, axis=(-2, -1))
    return (fewer + 0.5 * ties) / (x.shape[-1] * y.shape[-1])


def improvement_ci(x, y, confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES,
                   seed: int = CI_SEED) -> tuple[float, float]:  # fmt: skip
    """Percentile-bootstrap interval of the probability of improvement, each arm's seeds
    resampled on their own (independent runs), from a seeded generator."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(x) < 2 or len(y) < 2:
        return math.nan, math.nan
    result = stats.bootstrap(
        (x, y),
        _pairwise_improvement,
        vectorized=True,
        paired=False,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        **_seeding(seed),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def steps_table(group: Group, values: str = "steps") -> pd.DataFrame:
    """Mean steps of each evaluation: one row per seed, one column per evaluation round
    (`values="env_steps"`: the training transitions each seed had taken by then)."""
    frames = [
        run.eval.assign(seed=run.seed, env_steps=env_steps_of(run))
        if values == "env_steps"
        else run.eval.assign(seed=run.seed)
        for run in group.runs
    ]
    table = pd.concat(frames).pivot_table(
        index="seed", columns="round", values=values, aggfunc="mean"
    )
    return table.dropna(axis=1)  # rounds every seed evaluated (the same config: all of them)


def learning_curve(group: Group, x: str = "round") -> pd.DataFrame:
    """Figure 4's line for a group: round, mean over seeds, CI low, CI high, seeds; with
    `x="env_steps"` also env_steps, the mean over seeds of the training transitions taken
    before each evaluation."""
    table = steps_table(group)
    low, high = bootstrap_ci(table.to_numpy())
    curve = pd.DataFrame(
        {
            "round": table.columns.to_numpy(),
            "mean": table.mean(axis=0).to_numpy(),
            "low": low,
            "high": high,
            "seeds": len(table),
        }
    )
    if x == "env_steps":
        steps = steps_table(group, "env_steps")[table.columns]
        curve["env_steps"] = steps.mean(axis=0).to_numpy()
    return curve


def first_round_within(row: pd.Series, limit: float) -> float:
    """The first evaluation round whose mean steps is at most `limit`; inf if none."""
    hits = row.index[row.to_numpy() <= limit]
    return float(hits[0]) if len(hits) else math.inf


def summarize(groups: list[Group]) -> pd.DataFrame:
    """summary.csv: one row per group.

    final_steps is the mean over seeds of each seed's `schema.final_steps` (the mean over the
    episodes of its last FINAL_EVALS evaluations, as in its summary.json),
    with a 95% bootstrap interval; round_within_1.5x is the median over seeds of the first
    round at which steps to goal is at most 1.5x the optimum (inf when more than half the seeds
    never got there); success_rate is over every evaluation episode of every seed.
    final_steps_iqm is the interquartile mean over seeds with its bootstrap interval;
    worst_ratio is the worst seed's final steps over the optimum; seeds_goal_late counts the
    seeds whose every evaluation episode after the middle round reached the goal."""
    rows = []
    for group in groups:
        table = steps_table(group)
        final = group_final_steps(group)
        low, high = bootstrap_ci(final)
        iqm_low, iqm_high = iqm_ci(final)
        optimum = group.optimal_steps
        reached = table.apply(first_round_within, axis=1, limit=NEAR_OPTIMAL * optimum)
        episodes = pd.concat([run.eval for run in group.runs])
        rows.append(
            {
                "group": group.label,
                "seeds": len(group.runs),
                "final_steps": float(final.mean()),
                "final_steps_low": float(low),
                "final_steps_high": float(high),
                "optimal_steps": optimum,
                "final_ratio": float(final.mean()) / optimum,
                "final_steps_iqm": float(iqm(final)),
                "final_steps_iqm_low": iqm_low,
                "final_steps_iqm_high": iqm_high,
                "median_ratio": float(np.median(final)) / optimum,
                "worst_ratio": float(final.max()) / optimum,
                "seeds_goal_late": seeds_reaching_goal_late(group),
                "round_within_1.5x": float(np.median(reached.to_numpy())),
                "seeds_within_1.5x": int(np.isfinite(reached.to_numpy()).sum()),
                "success_rate": float(episodes["success"].mean()),
            }
        )
    return pd.DataFrame(rows)


def group_final_steps(group: Group) -> np.ndarray:
    """Each seed's final steps to goal (`schema.final_steps`), in seed order."""
    return np.array([final_steps(r.eval["round"], r.eval["steps"]) for r in group.runs])


def seeds_reaching_goal_late(group: Group) -> int:
    """Seeds whose every evaluation episode after the middle of training reached the goal."""
    total = group.config.schedule.total
    return sum(reached_goal_late(r.eval["round"], r.eval["success"], total) for r in group.runs)


def improvements(groups: list[Group]) -> pd.DataFrame:
    """improvement.csv: for every ordered pair of groups, the probability that a seed of the
    first needs fewer final steps than a seed of the second, with its bootstrap interval."""
    finals = {g.label: group_final_steps(g) for g in groups}
    rows = []
    for a, x in finals.items():
        for b, y in finals.items():
            if a != b:
                low, high = improvement_ci(x, y)
                rows.append(
                    {
                        "group": a,
                        "against": b,
                        "p_fewer_steps": probability_of_improvement(x, y),
                        "p_low": low,
                        "p_high": high,
                    }
                )
    return pd.DataFrame(rows, columns=["group", "against", "p_fewer_steps", "p_low", "p_high"])


def markdown_table(summary: pd.DataFrame) -> str:
    """The summary as a short Markdown table for the terminal."""
    header = (
        "| group | seeds | final steps to goal (95% CI) | IQM (95% CI) | optimum | × optimum "
        "| round within 1.5× optimum (median) | goal reached |"
    )
    lines = [header, "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for row in summary.to_dict("records"):
        ci = ""
        if math.isfinite(row["final_steps_low"]):
            ci = f" [{row['final_steps_low']:.1f}, {row['final_steps_high']:.1f}]"
        iqm_ci_text = ""
        if math.isfinite(row["final_steps_iqm_low"]):
            iqm_ci_text = f" [{row['final_steps_iqm_low']:.1f}, {row['final_steps_iqm_high']:.1f}]"
        within = row["round_within_1.5x"]
        reached = f"{within:g}" if math.isfinite(within) else "never"
        if row["seeds"] > 1:
            reached += f" ({row['seeds_within_1.5x']} of {row['seeds']} seeds get there)"
        lines.append(
            f"| {row['group']} | {row['seeds']} | {row['final_steps']:.1f}{ci} "
            f"| {row['final_steps_iqm']:.1f}{iqm_ci_text} | {row['optimal_steps']:g} "
            f"| {row['final_ratio']:.2f} | {reached} "
            f"| {row['success_rate']:.0%} |"
        )
    return "\n".join(lines)


# -- the Q-value map --------------------------------------------------------------------------
@dataclass
class QMap:
    """max_a Q over a grid of robot positions at one heading. `fell_back` marks cells where every
    action's prediction fell back to q_default; `unreachable` cells whose centre lies inside an
    obstacle grown by the robot's radius (no pose there; value NaN, not fallen back)."""

    x_edges: np.ndarray  # cell edges, px
    y_edges: np.ndarray
    value: np.ndarray  # shape (len(y), len(x))
    fell_back: np.ndarray
    heading: float
    q_default: float
    unreachable: np.ndarray | None = None


def q_map(run: Run, nx: int = 60, ny: int = 160, heading: float = math.pi / 2) -> QMap:
    """The greedy value of the run's final Q-function wherever the robot's centre can be, short
    of the reward area, facing `heading` (the far end by default)."""
    agent = load_run_agent(run)
    env = run.config.env
    task = CorridorEnv.from_config(env).task
    geometry = task.geometry
    r = env.robot_radius
    x_edges = np.linspace(r, env.width - r, nx + 1)
    y_edges = np.linspace(r, geometry.goal_y, ny + 1)
    xs, ys = (x_edges[:-1] + x_edges[1:]) / 2, (y_edges[:-1] + y_edges[1:]) / 2
    value = np.empty((ny, nx))
    fell_back = np.zeros((ny, nx), dtype=bool)
    unreachable = np.zeros((ny, nx), dtype=bool)
    q_default = run.config.agent.q_default
    for i, y in enumerate(ys):
        with held():  # a row's kernel calls in one held block, not two blocks each: half the CPU
            for j, x in enumerate(xs):
                if hits_obstacle(x, y, r, geometry.obstacles):
                    unreachable[i, j] = True
                    value[i, j] = np.nan
                    continue
                # the greedy value as the run's value model has it (max over u for real actions,
                # r + γ·V̂ after each move for afterstates), and whether it fell back throughout
                value[i, j], fell_back[i, j] = agent.state_value((x, y, heading), task)
    return QMap(x_edges, y_edges, value, fell_back, heading, q_default, unreachable)
