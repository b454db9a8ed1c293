"""What a search is: `TuneConfig` (the `tune/` group's schema), its composition with the
experiment it tunes, and the search space read from YAML into Optuna's distributions.

A space is a mapping from a key of the experiment's config to one parameter:

    agent.alpha:     {type: float, low: 0.4, high: 1.0}          # uniform; `step: 0.001` to grid
    agent.kappa:     {type: float, low: 0.003, high: 0.03, log: true}
    agent.min_points: {type: int, low: 5, high: 8}                 # `step`, `log` as for floats
    agent.gamma:     {type: categorical, choices: [0.95, 0.99]}
    schedule:        {type: categorical, choices: [{phase1_rounds: 20, phase2_rounds: 60}, ...]}

A categorical choice that is a mapping sets several keys under the parameter's key at once (the
phase split above keeps 80 rounds in all); Optuna sees it as a label, `phase1_rounds=20
phase2_rounds=60`. Every key must exist in the composed experiment and every bound and choice
must pass the experiment's own checks, so a malformed space is refused before any trial runs.
"""

from __future__ import annotations

import copy
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from corridor_rl.common.checks import ConfigError, Rule, check, config_error_from, first_line
from corridor_rl.run.config import PRESENTATION_KEYS, TrainConfig, build, register_configs

SAMPLERS = ("tpe", "random", "cmaes")
PRUNERS = ("successive_halving", "hyperband", "none")
CLUSTERS = ("slurm", "local")
PARAM_TYPES = ("float", "int", "categorical")
# Groups of the experiment: `G=V` on the command line chooses a file, which best.yaml can only
# name in its defaults list.
EXPERIMENT_GROUPS = ("env", "agent", "policy", "schedule", "eval", "teacher")

SUBMIT_RULES = {
    "jobs": Rule("int", low=0),
    "cluster": Rule("str", choices=CLUSTERS),
    "partition": Rule("str", null=True),
    **dict.fromkeys(("timeout_min", "cpus_per_task"), Rule("int", low=1)),
    "mem_gb": Rule(low=0, closed="right"),
}


@dataclass
class SubmitConfig:
    """`tune.submit.jobs=N`: run the workers as N cluster jobs through submitit (the library
    behind Hydra's submitit launcher), each with tune.submit.cpus_per_task workers."""

    jobs: int = 0  # 0: run the workers here
    cluster: str = "slurm"  # or local: the same jobs as processes on this machine
    partition: str | None = None
    timeout_min: int = 120
    cpus_per_task: int = 1
    mem_gb: float = 2.0

    def __post_init__(self):
        check(self, SUBMIT_RULES, "tune.submit.")


def rising(values) -> bool:
    return all(a < b for a, b in zip(values, values[1:], strict=False))


TUNE_RULES = {
    "trials": Rule("int", low=1),
    "stages": Rule(
        "int",
        low=1,
        form="list",
        test=rising,
        reason="must be a rising list of seed counts >= 1, e.g. [4,10,20]",
    ),
    "first_seed": Rule("int", low=0),
    "sampler": Rule("str", choices=SAMPLERS),
    "pruner": Rule("str", choices=PRUNERS),
    "reduction_factor": Rule("int", low=2),
    "jobs": Rule("int", low=0, note="0: every core"),
    **dict.fromkeys(("timeout_s", "grace_s"), Rule(low=0, closed="right")),
    "late_penalty": Rule(low=0),
    "space": Rule("any", test=bool, reason="is empty: declare at least one parameter"),
}


@dataclass
class TuneConfig:
    """`tune=NAME`: one search. `corridor-rl tune tune=NAME tune.KEY=VALUE` sets any field."""

    trials: int = 40  # the study's total (complete + pruned): rerunning finishes the study
    stages: list[int] = field(default_factory=lambda: [4, 10, 20])  # seeds after each stage
    first_seed: int = 0  # seeds first_seed .. first_seed + stages[-1] - 1
    storage: str | None = None  # SQLAlchemy URL or a journal file; default OUT/study.db
    study_name: str | None = None  # default: NAME
    out: str | None = None  # trials.csv, runs.csv, best.yaml, plots; default outputs/tune/NAME
    sampler: str = "tpe"
    seed: int = 2026  # the sampler's seed (trial n draws with seed + n)
    pruner: str = "successive_halving"
    reduction_factor: int = 3  # the pruner's: the best 1/3 of a stage go on to the next
    jobs: int = 0  # worker processes; 0: every core
    timeout_s: float = 900.0  # a trial still running after this is pruned (timed_out=true)
    late_penalty: float = 0.1  # added to the score per seed missing the goal late in training
    grace_s: float = 300.0  # a running trial silent this long (its process gone) is rerun
    baseline: bool = False  # the first trial is the experiment's own settings
    enqueue: list[Any] = field(default_factory=list)  # trials to run first: {key: value}
    overrides: list[str] = field(default_factory=list)  # the experiment, as `train` takes it
    tasks: dict[str, list[str]] = field(default_factory=dict)  # several experiments: mean score
    space: dict[str, Any] = field(default_factory=dict)
    progress: bool = True  # a bar over trials
    submit: SubmitConfig = field(default_factory=SubmitConfig)

    def __post_init__(self):
        check(self, TUNE_RULES, "tune.")

    @property
    def workers(self) -> int:
        return self.jobs or os.cpu_count() or 1


def register_tune_configs() -> None:
    """The experiment's store (as `train` has it), `tune/base_tune`, and the search's primary
    config `tune_root`, whose one group is `tune/`."""
    register_configs()
    cs = ConfigStore.instance()
    cs.store(group="tune", name="base_tune", node=TuneConfig)
    cs.store(name="tune_root", node={"defaults": [{"tune": "???"}, "_self_"]})


@dataclass
class Search:
    """A composed search: its settings, and each task's experiment (plain, resolved)."""

    name: str
    settings: TuneConfig
    tasks: dict[str, dict]  # task name -> the experiment's config, without seed/progress
    space: dict[str, Param]
    shared_overrides: list[str]  # the overrides every task shares (for best.yaml)

    @property
    def study_name(self) -> str:
        return self.settings.study_name or self.name

    @property
    def out(self) -> Path:
        return Path(self.settings.out or f"outputs/tune/{self.name}")

    @property
    def storage(self) -> str:
        return self.settings.storage or f"sqlite:///{(self.out / 'study.db').as_posix()}"


def compose_search(
    name: str, tune_overrides: list[str], experiment_overrides: list[str], conf_dir: Path
) -> Search:
    """Compose `tune=NAME` with its overrides and the experiment(s) with theirs, as `train`
    composes (Hydra's compose API over the same conf/); one ConfigError if anything is off."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_tune_configs()
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3", job_name="tune"):
        overrides = [f"tune={name}", *tune_overrides]
        try:
            root = compose(config_name="tune_root", overrides=overrides)
        except Exception as ex:
            error = config_error_from(ex, overrides)
            for free in ("tune.space.", "tune.tasks.", "tune.enqueue."):
                if (error.key or "").startswith(free) and "unknown key" in error.allowed:
                    raise ConfigError(
                        error.key,
                        error.value,
                        f"new keys under {free[:-1]} need ++ on the command line, e.g. "
                        "++tune.space={agent.alpha:{type:float,low:0.1,high:1}}",
                    ) from None
            raise error from None
        if "tune" not in root or not isinstance(root.tune, DictConfig):
            raise ConfigError("tune", name, "not a search (conf/tune/NAME.yaml)")
        try:
            settings: TuneConfig = OmegaConf.to_object(root.tune)
        except Exception as ex:
            raise config_error_from(ex, overrides, root) from None
        task_overrides = settings.tasks or {"default": []}
        tasks = {}
        for task, extra in task_overrides.items():
            ovr = [*settings.overrides, *extra, *experiment_overrides]
            check_overrides(ovr)
            try:
                cfg = compose(config_name="config", overrides=ovr)
            except Exception as ex:
                raise config_error_from(ex, ovr) from None
            build(cfg)  # the experiment itself: unknown keys, types, ranges
            tasks[task] = experiment_plain(cfg)
    first = next(iter(tasks.values()))
    space = parse_space(settings.space, first)
    for plain in tasks.values():
        check_space_against(space, plain)
    shared = [*settings.overrides, *experiment_overrides]
    return Search(name, settings, tasks, space, shared)


REFUSED = {  # the experiment's keys a search sets itself
    "seed": "set by the search (tune.first_seed, tune.stages)",
    "hydra": "tune runs its own workers (tune.jobs), or cluster jobs (tune.submit)",
    "sweep": "tune takes one experiment, no sweep",
}


def check_overrides(overrides: list[str]) -> None:
    for text in overrides:
        key, _, value = text.lstrip("~+").partition("=")
        root = key.partition(".")[0].partition("/")[0]
        if root in REFUSED:
            raise ConfigError(key, value, REFUSED[root])


def experiment_plain(cfg: DictConfig) -> dict:
    plain = OmegaConf.to_container(cfg, resolve=True)
    for key in (*PRESENTATION_KEYS, "seed"):
        plain.pop(key, None)
    return plain


def train_config(plain: dict, values: dict[str, Any], seed: int) -> tuple[TrainConfig, dict]:
    """The checked TrainConfig of one run of a trial, and its comparable config."""
    from corridor_rl.run.config import structured

    run = OmegaConf.create(copy.deepcopy(plain))
    for key, value in values.items():
        OmegaConf.update(run, key, value, merge=False)
    run.seed = seed
    comparable = OmegaConf.to_container(run)
    return build(structured(OmegaConf.merge(run, {"progress": False}))), comparable


# -- the space ---------------------------------------------------------------------------------
ABSENT = object()  # OmegaConf.select's answer for a key the experiment lacks
BOUNDS = {  # float and int parameters; Optuna's distributions refuse the rest of what is off
    kind: {
        "low": Rule(kind),
        "high": Rule(
            kind, low=lambda c: c.low, closed="neither", reason=lambda c: f"must be > low ({c.low})"
        ),
        "log": Rule("bool"),
        "step": Rule(kind, null=True),
    }
    for kind in ("number", "int")
}
CHOICES = {"choices": Rule("any", form="list", reason="must be a non-empty list")}


@dataclass
class Param:
    """One parameter of the space: its Optuna name and distribution, and the keys it sets."""

    name: str
    kind: str
    distribution: Any  # optuna.distributions.BaseDistribution
    labels: dict[str, dict] | None = None  # categorical mapping choices: label -> {key: value}

    def suggest(self, trial):
        d = self.distribution
        if self.kind == "categorical":
            return trial.suggest_categorical(self.name, list(d.choices))
        suggest = trial.suggest_float if self.kind == "float" else trial.suggest_int
        return suggest(self.name, d.low, d.high, step=d.step, log=d.log)

    def assignments(self, value) -> dict[str, Any]:
        """The experiment keys this parameter's Optuna value sets."""
        if self.labels is not None:
            return {f"{self.name}.{k}": v for k, v in self.labels[value].items()}
        if self.kind == "float" and self.distribution.step is not None:
            value = float(f"{value:.12g}")  # on its grid: 0.974, not 0.9740000000000001
        return {self.name: value}

    def value_of(self, plain: dict):
        """The experiment's own setting as this parameter's Optuna value (for baseline)."""
        cfg = OmegaConf.create(plain)
        if self.labels is None:
            return OmegaConf.select(cfg, self.name)
        for label, sets in self.labels.items():
            if all(OmegaConf.select(cfg, f"{self.name}.{k}") == v for k, v in sets.items()):
                return label
        raise ConfigError(
            "tune.baseline",
            True,
            f"the experiment's {self.name} is none of the choices of tune.space.{self.name}",
        )

    def corners(self) -> list[Any]:
        """Values whose checks cover the whole range: the bounds, or every choice."""
        d = self.distribution
        return [d.low, d.high] if self.kind in ("float", "int") else list(d.choices)


def label_of(choice: dict) -> str:
    return " ".join(f"{k}={v}" for k, v in choice.items())


def parse_space(space: dict, experiment: dict) -> dict[str, Param]:
    """The YAML space as Params; a ConfigError naming the first malformed parameter."""
    params = {name: parse_param(name, spec) for name, spec in space.items()}
    check_space_against(params, experiment)
    return params


def parse_param(name: str, spec) -> Param:
    """One parameter: its fields' types here, the rest by building Optuna's distribution,
    whose ValueError (or warning, where it would move `high` onto the grid) is the refusal."""
    from optuna.distributions import (
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )

    where = f"tune.space.{name}"
    if not isinstance(spec, dict):
        raise ConfigError(where, spec, "must be a mapping with type: float, int or categorical")
    kind = spec.get("type")
    check({"type": kind}, {"type": Rule("str", choices=PARAM_TYPES)}, f"{where}.")
    rules = CHOICES if kind == "categorical" else BOUNDS["number" if kind == "float" else "int"]
    extra = sorted(set(spec) - {"type", *rules})
    if extra:
        allowed = ", ".join(["type", *rules])
        raise ConfigError(f"{where}.{extra[0]}", spec[extra[0]], f"unknown; allowed: {allowed}")
    fields = {**dict.fromkeys(rules), "log": False, **spec}
    check(fields, rules, f"{where}.")
    if kind == "categorical" and all(isinstance(c, dict) for c in spec["choices"]):
        labels = {label_of(c): c for c in spec["choices"]}
        if len(labels) < len(spec["choices"]):
            raise ConfigError(f"{where}.choices", spec["choices"], "has duplicates")
        return Param(name, kind, CategoricalDistribution(list(labels)), labels)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            if kind == "categorical":
                dist = CategoricalDistribution(spec["choices"])
            elif kind == "float":
                dist = FloatDistribution(
                    fields["low"], fields["high"], fields["log"], fields["step"]
                )
            else:
                step = 1 if fields["step"] is None else fields["step"]
                dist = IntDistribution(fields["low"], fields["high"], fields["log"], step)
    except (ValueError, Warning) as ex:
        flow = yaml.safe_dump(spec, default_flow_style=True, sort_keys=False).strip()
        raise ConfigError(None, None, f"{where}={flow}: {first_line(ex)}") from None
    return Param(name, kind, dist)


def check_space_against(params: dict[str, Param], experiment: dict) -> None:
    """Every key the space sets exists in the experiment, and every bound and choice passes
    the experiment's checks (one run config built with each, the others left as they are)."""
    cfg = OmegaConf.create(experiment)
    for param in params.values():
        where = f"tune.space.{param.name}"
        for corner in param.corners():
            for key in param.assignments(corner):
                if OmegaConf.select(cfg, key, default=ABSENT) is ABSENT:
                    agent = experiment["agent"]["name"]
                    raise ConfigError(
                        None, None, f"{where}: no key {key} in the experiment (agent={agent})"
                    )
            try:
                train_config(experiment, param.assignments(corner), seed=0)
            except ConfigError as ex:
                raise ConfigError(
                    where, corner, f"outside what the experiment takes: {ex}"
                ) from None
            except Exception as ex:  # a wrong type, caught by OmegaConf
                raise ConfigError(where, corner, f"{config_error_from(ex)}") from None


def baseline_params(search: Search) -> dict[str, Any]:
    first = next(iter(search.tasks.values()))
    return {name: p.value_of(first) for name, p in search.space.items()}


def check_enqueued(search: Search) -> list[dict]:
    """tune.enqueue's trials as Optuna params (each key a parameter of the space)."""
    out = []
    for i, trial in enumerate(search.settings.enqueue):
        if not isinstance(trial, dict) or not set(trial) <= set(search.space):
            raise ConfigError(
                f"tune.enqueue[{i}]",
                trial,
                f"must be a mapping of parameters of tune.space ({', '.join(search.space)})",
            )
        params = {}
        for k, v in trial.items():
            p = search.space[k]
            params[k] = label_of(v) if p.labels is not None and isinstance(v, dict) else v
            if p.kind == "categorical" and params[k] not in p.distribution.choices:
                raise ConfigError(f"tune.enqueue[{i}].{k}", v, "not one of its choices")
        out.append(params)
    return out
