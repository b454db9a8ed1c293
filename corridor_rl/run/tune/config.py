"""What a search is: `TuneConfig` (the `tune/` group's schema), its composition with the
experiment it tunes (as `train` composes it), and the YAML space as Optuna's distributions,
each bound and choice checked against the experiment before any trial runs (docs/tuning.md)."""

from __future__ import annotations

import itertools
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

from corridor_rl.common.checks import ConfigError, Rule, check, config_error_from, first_line
from corridor_rl.run.config import GROUPS, build, register_configs, reject_unknown_keys, structured
from corridor_rl.run.resume import comparable_config

# The experiment's groups: `G=V` on the command line chooses a file, for best.yaml's defaults.
EXPERIMENT_GROUPS = ("agent", *GROUPS)
SUBMIT_RULES = {
    "jobs": Rule("int", low=0),
    "cluster": Rule("str", choices=("slurm", "local")),
    "partition": Rule("str", null=True),
    **dict.fromkeys(("timeout_min", "cpus_per_task"), Rule("int", low=1)),
    "mem_gb": Rule(low=0, closed="right"),
}


@dataclass
class SubmitConfig:
    """`tune.submit.jobs=N`: the workers as N cluster jobs through submitit."""

    jobs: int = 0  # 0: run the workers here
    cluster: str = "slurm"  # or local: the same jobs as processes on this machine
    partition: str | None = None
    timeout_min: int = 120
    cpus_per_task: int = 1  # workers per job
    mem_gb: float = 2.0

    def __post_init__(self):
        check(self, SUBMIT_RULES, "tune.submit.")


RISING = "must be a rising list of seed counts >= 1, e.g. [4,10,20]"
TUNE_RULES = {
    "trials": Rule("int", low=1),
    "stages": Rule(
        "int", low=1, form="list", test=lambda v: list(v) == sorted(set(v)), reason=RISING
    ),
    "first_seed": Rule("int", low=0),
    "sampler": Rule("str", choices=("tpe", "random", "cmaes")),
    "pruner": Rule("str", choices=("successive_halving", "hyperband", "none")),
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
    plots: bool = True  # Optuna's plots in tune.out after every command (false: tables only)
    submit: SubmitConfig = field(default_factory=SubmitConfig)

    def __post_init__(self):
        check(self, TUNE_RULES, "tune.")


@dataclass
class Search:
    """A composed search: its settings, each task's experiment (plain, resolved, no seed) and
    the space; where its study and files live."""

    name: str
    settings: TuneConfig
    tasks: dict[str, dict]
    space: dict[str, Param]
    shared_overrides: list[str]  # the overrides every task shares (for best.yaml)
    study_name: str
    out: Path
    storage: str


def compose_search(
    name: str, tune_overrides: list[str], experiment_overrides: list[str], conf_dir: Path
) -> Search:
    """`tune=NAME` with its overrides, and each task's experiment with theirs, by Hydra's
    compose API over the same conf/ as `train`; one ConfigError if anything is off."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    ConfigStore.instance().store(group="tune", name="base_tune", node=TuneConfig)
    ConfigStore.instance().store(name="tune_root", node={"defaults": [{"tune": "???"}, "_self_"]})
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3", job_name="tune"):
        overrides = [f"tune={name}", *tune_overrides]
        try:
            root = compose(config_name="tune_root", overrides=overrides)
        except Exception as ex:
            error = config_error_from(ex, overrides)
            free = re.match(r"tune\.(space|tasks|enqueue)\.", error.key or "")
            typed = [  # the override that failed, when it reaches into an entry's fields
                o
                for o in overrides
                if o.startswith(f"{error.key}.") and re.match(r"tune\.space(\.[^.=]+){3,}=", o)
            ]
            if typed:  # `tune.space.agent.alpha.low=2`
                key, _, value = typed[0].partition("=")
                entry, _, field = key.removeprefix("tune.space.").rpartition(".")
                why = f"the space's entries are named with dots ({entry}), which a dotted key "
                why += f"cannot reach: ++tune.space={{{entry}:{{{field}:{value}}}}} changes it"
                raise ConfigError(None, None, f"{typed[0]}: {why}") from None
            if free and "unknown key" in error.allowed:
                why = f"new keys under tune.{free[1]} need ++ on the command line, e.g. "
                why += "++tune.space={agent.alpha:{type:float,low:0.1,high:1}}"
                raise ConfigError(error.key, error.value, why) from None
            raise error from None
        if not isinstance(root.get("tune"), DictConfig):
            raise ConfigError("tune", name, "not a search (conf/tune/NAME.yaml)")
        reject_unknown_keys(root.tune, TuneConfig, "tune.")  # `+tune.nope=1` adds a key
        try:
            settings: TuneConfig = OmegaConf.to_object(root.tune)
        except Exception as ex:
            raise config_error_from(ex, overrides, root) from None
        tasks = {}
        for task, extra in (settings.tasks or {"default": []}).items():
            ovr = [*settings.overrides, *extra, *experiment_overrides]
            for text in ovr:  # the keys a search sets itself
                key, _, value = text.lstrip("~+").partition("=")
                if refused(key):
                    raise ConfigError(key, value, refused(key))
            try:
                cfg = compose(config_name="config", overrides=ovr)
            except Exception as ex:
                raise config_error_from(ex, ovr) from None
            build(cfg)  # the experiment itself: unknown keys, types, ranges
            tasks[task] = {k: v for k, v in comparable_config(cfg).items() if k != "seed"}
    space = parse_space(settings.space, *tasks.values())
    out = Path(settings.out or f"outputs/tune/{name}")
    storage = settings.storage or f"sqlite:///{(out / 'study.db').as_posix()}"
    shared = [*settings.overrides, *experiment_overrides]
    return Search(name, settings, tasks, space, shared, settings.study_name or name, out, storage)


REFUSED = {  # the experiment's keys a search sets itself
    "seed": "set by the search (tune.first_seed, tune.stages)",
    "hydra": "tune runs its own workers (tune.jobs), or cluster jobs (tune.submit)",
    "sweep": "tune takes one experiment, no sweep",
}


def refused(key: str) -> str | None:
    """Why the search sets `key` (`seed`, `hydra.*`, `sweep`) itself, or None."""
    return REFUSED.get(re.split("[./]", key)[0])


def train_config(plain: dict, values: dict[str, Any], seed: int) -> tuple:
    """One run of a trial: its config as `train` keeps it in .hydra/, and its TrainConfig."""
    cfg = OmegaConf.create({**plain, "seed": seed, "progress": False, "resume": False})
    for key, value in values.items():
        OmegaConf.update(cfg, key, value, merge=False)
    return cfg, build(structured(cfg))


ABSENT = object()  # OmegaConf.select's answer for a key the experiment lacks
FIELDS = {  # a parameter's own fields; Optuna's distributions refuse the rest of what is off
    kind: {
        "low": Rule(rule),
        "high": Rule(
            rule, low=lambda c: c.low, closed="neither", reason=lambda c: f"must be > low ({c.low})"
        ),
        "log": Rule("bool"),
        "step": Rule(rule, null=True),
    }
    for kind, rule in (("float", "number"), ("int", "int"))
}
FIELDS["categorical"] = {"choices": Rule("any", form="list", reason="must be a non-empty list")}
DISTRIBUTIONS = dict(
    float=FloatDistribution, int=IntDistribution, categorical=CategoricalDistribution
)


@dataclass
class Param:
    """One parameter: its Optuna name and distribution, and for a categorical of mappings the
    keys each choice sets (to Optuna a label, `phase1_rounds=20 phase2_rounds=60`)."""

    name: str
    distribution: Any  # optuna.distributions.BaseDistribution
    labels: dict[str, dict] | None = None  # label -> {key: value}

    def shown(self, value):
        """A stepped float on its grid: 0.974, not Optuna's 0.9740000000000001."""
        if isinstance(self.distribution, FloatDistribution) and self.distribution.step:
            return float(f"{value:.12g}")
        return value

    def assignments(self, value) -> dict[str, Any]:
        """The experiment keys this parameter's Optuna value sets."""
        if self.labels is not None:
            return {f"{self.name}.{k}": v for k, v in self.labels[value].items()}
        return {self.name: self.shown(value)}

    def value_of(self, cfg: DictConfig):
        """The experiment's own setting as this parameter's Optuna value (for tune.baseline)."""
        for label, sets in (self.labels or {}).items():
            if all(OmegaConf.select(cfg, f"{self.name}.{k}") == v for k, v in sets.items()):
                return label
        value = OmegaConf.select(cfg, self.name)
        if value not in getattr(self.distribution, "choices", [value]):
            why = f"the experiment's {self.name} is none of the choices of tune.space.{self.name}"
            raise ConfigError("tune.baseline", True, why)
        return value


def label_of(choice: dict) -> str:
    return " ".join(f"{k}={v}" for k, v in choice.items())


def parse_space(space: dict, *experiments: dict) -> dict[str, Param]:
    """The YAML space as Params, each key one that every experiment has and each bound and choice
    one it takes (a run built with it); else a ConfigError naming the first malformed one."""
    params = {name: parse_param(name, spec) for name, spec in space.items()}
    for experiment, param in itertools.product(experiments, params.values()):
        cfg, where, d = OmegaConf.create(experiment), f"tune.space.{param.name}", param.distribution
        for corner in d.choices if isinstance(d, CategoricalDistribution) else (d.low, d.high):
            sets = param.assignments(corner)
            for key in sets:
                if refused(key):  # `seed`: set by the search itself
                    raise ConfigError(None, None, f"{where}: {refused(key)}")
                if OmegaConf.select(cfg, key, default=ABSENT) is ABSENT:
                    why = f"no key {key} in the experiment (agent={experiment['agent']['name']})"
                    raise ConfigError(None, None, f"{where}: {why}")
            try:
                train_config(experiment, sets, seed=0)
            except ConfigError as ex:
                why = f"outside what the experiment takes: {ex}"
                raise ConfigError(where, corner, why) from None
            except Exception as ex:  # a wrong type, caught by OmegaConf
                raise ConfigError(where, corner, f"{config_error_from(ex)}") from None
    return params


def parse_param(name: str, spec) -> Param:
    """One parameter: its fields' types here, the rest by building Optuna's distribution,
    whose ValueError (or warning, where it would move `high` onto the grid) is the refusal."""
    where = f"tune.space.{name}"
    if not isinstance(spec, dict):
        raise ConfigError(where, spec, "must be a mapping with type: float, int or categorical")
    check({"type": spec.get("type")}, {"type": Rule("str", choices=tuple(FIELDS))}, f"{where}.")
    kind, rules = spec["type"], FIELDS[spec["type"]]
    extra = sorted(set(spec) - {"type", *rules})
    if extra:
        allowed = ", ".join(["type", *rules])
        raise ConfigError(f"{where}.{extra[0]}", spec[extra[0]], f"unknown; allowed: {allowed}")
    f = {**dict.fromkeys(rules), "log": False, **spec}
    check(f, rules, f"{where}.")
    labels = None
    if kind == "categorical" and all(isinstance(c, dict) for c in f["choices"]):
        labels = {label_of(c): c for c in f["choices"]}
        if len(labels) < len(f["choices"]):
            raise ConfigError(f"{where}.choices", f["choices"], "has duplicates")
        f["choices"] = list(labels)  # to Optuna, each mapping is its label
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            dist = DISTRIBUTIONS[kind](**{k: f[k] for k in rules if f[k] is not None})
    except (ValueError, Warning) as ex:
        flow = yaml.safe_dump(spec, default_flow_style=True, sort_keys=False).strip()
        raise ConfigError(None, None, f"{where}={flow}: {first_line(ex)}") from None
    return Param(name, dist, labels)


def queued_trials(search: Search) -> list[dict]:
    """The trials to run first as Optuna params: the experiment's own settings (tune.baseline),
    then tune.enqueue's, each key a parameter of the space."""
    queued = []
    if search.settings.baseline:
        cfg = OmegaConf.create(next(iter(search.tasks.values())))
        queued.append({name: p.value_of(cfg) for name, p in search.space.items()})
    for i, trial in enumerate(search.settings.enqueue):
        if not isinstance(trial, dict) or not set(trial) <= set(search.space):
            why = f"must be a mapping of parameters of tune.space ({', '.join(search.space)})"
            raise ConfigError(f"tune.enqueue[{i}]", trial, why)
        params = {}
        for k, v in trial.items():
            p = search.space[k]
            params[k] = label_of(v) if p.labels is not None and isinstance(v, dict) else v
            if params[k] not in getattr(p.distribution, "choices", [params[k]]):
                raise ConfigError(f"tune.enqueue[{i}].{k}", v, "not one of its choices")
        queued.append(params)
    return queued
