"""Whether a run directory already holds this run, completed: the one answer that `train`'s
resume (run/app.py) and tune's seeds (run/tune/study.py) both use.

A run is complete when its summary.json exists (written last, atomically) holding the config it
ran with and its `.hydra/` files; it is this run when that config is this one's, a key added to
the code since counting as the same at its default (`same_config`).
"""

from __future__ import annotations

from dataclasses import MISSING, fields, is_dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from corridor_rl.run import files
from corridor_rl.run.config import PRESENTATION_KEYS, TrainConfig, agent_schema


class RunDirError(RuntimeError):
    """The run directory holds a completed run that this run must not touch."""


def comparable_config(cfg) -> dict:
    """The config that decides a run's results (without how it is shown or resumed)."""
    node = cfg if isinstance(cfg, DictConfig) else OmegaConf.create(cfg)
    plain = OmegaConf.to_container(node, resolve=True)
    for key in PRESENTATION_KEYS:
        plain.pop(key, None)
    return plain


def same_config(old: dict, new: dict) -> bool:
    """Whether a completed run's config is this one. A key the completed run did not have yet
    (an option added since) counts as the same when this run leaves it at its default: every
    new option defaults to the behaviour that came before it, bit for bit."""
    kind = agent_schema((new.get("agent") or {}).get("name", "hedger"))
    return _same(old, new, section_defaults(agent=kind()))


def section_defaults(**given) -> dict:
    """Every section of `TrainConfig` at its default, each built alone: a whole TrainConfig
    would check that its sections go together, and SAC's agent does not with the default
    (discrete) actions."""
    plain = {}
    for spec in fields(TrainConfig):
        if spec.name in given:
            value = given[spec.name]
        elif spec.default_factory is not MISSING:
            value = spec.default_factory()
        else:
            value = spec.default
        plain[spec.name] = (
            OmegaConf.to_container(OmegaConf.structured(value)) if is_dataclass(value) else value
        )
    return plain


def _same(old, new, defaults) -> bool:
    if not (isinstance(old, dict) and isinstance(new, dict)):
        return old == new
    for key, value in new.items():
        if key not in old:
            if not (isinstance(defaults, dict) and defaults.get(key) == value):
                return False
        elif not _same(old[key], value, defaults.get(key) if isinstance(defaults, dict) else None):
            return False
    return set(old) <= set(new)


def completed_run(run_dir: Path) -> dict | None:
    """The summary of the completed run in `run_dir`, None when it holds none, RunDirError
    when its summary.json cannot be read or lacks what a completed run records."""
    summary_path = run_dir / files.SUMMARY
    if not summary_path.exists():
        return None
    try:
        summary = files.read_summary(summary_path)
    except files.RunFileError as ex:
        raise RunDirError(f"{summary_path}: {ex}; move it away to rerun") from None
    if not {"config", "hydra_files"} <= summary.keys():
        raise RunDirError(f"{summary_path}: no config in it; move it away to rerun")
    return summary


def same_completed_run(run_dir: Path, config: dict) -> dict | None:
    """The summary when `run_dir` holds this run (`config`, comparable), completed; else None
    (nothing there, a run cut short or unreadable, or another config)."""
    try:
        summary = completed_run(run_dir)
    except RunDirError:
        return None
    return summary if summary is not None and same_config(summary["config"], config) else None


def record_completed(run_dir: Path, summary: dict, cfg) -> dict:
    """summary.json, last, with the run's config and its `.hydra/` files: the run completed."""
    summary["config"] = comparable_config(cfg)
    hydra_dir = run_dir / ".hydra"
    summary["hydra_files"] = {p.name: p.read_text() for p in sorted(hydra_dir.glob("*.yaml"))}
    files.write_summary(run_dir / files.SUMMARY, summary)
    return summary
