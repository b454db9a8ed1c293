"""`corridor-rl train`: the Hydra app around one run, with the guards that keep results safe."""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from corridor_rl.config import PRESENTATION_KEYS, TrainConfig, register_configs
from corridor_rl.experiment import run_experiment, write_summary


def find_conf_dir() -> Path:
    """`conf/` ships inside the installed package; in a source checkout it sits beside it."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "conf", here.parent / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(f"no conf/config.yaml beside {here}: the installation is broken")


class RunDirError(RuntimeError):
    """The run directory holds a completed run that this run must not touch."""


class Interrupted(Exception):
    pass


def comparable_config(cfg: DictConfig) -> dict:
    """The config that decides a run's results (without how it is shown or resumed)."""
    plain = OmegaConf.to_container(cfg, resolve=True)
    for key in PRESENTATION_KEYS:
        plain.pop(key, None)
    return plain


def hydra_files(run_dir: Path) -> dict[str, str]:
    hydra_dir = run_dir / ".hydra"
    return {p.name: p.read_text() for p in sorted(hydra_dir.glob("*.yaml"))}


def guard_completed_run(run_dir: Path, cfg: DictConfig, resume: bool) -> dict | None:
    """A completed run is kept as it is: skipped on resume with the same config, else refused.

    Hydra has already rewritten `.hydra/` when a job starts, so its files are put back."""
    summary_path = run_dir / "summary.json"
    if not summary_path.exists():
        return None
    try:
        summary = json.loads(summary_path.read_text())
        stored_config, stored_files = summary["config"], summary["hydra_files"]
    except (ValueError, KeyError) as ex:
        raise RunDirError(f"{summary_path}: unreadable ({ex}); move it away to rerun") from None
    for name, text in stored_files.items():
        (run_dir / ".hydra" / name).write_text(text)
    same = stored_config == comparable_config(cfg)
    if same and resume:
        print(
            f"corridor-rl: {run_dir} already completed with this config; skipped (resume=true)",
            file=sys.stderr,
        )
        return summary
    if same:
        raise RunDirError(
            f"{run_dir}: already holds this completed run; pass resume=true to "
            "skip it, or choose another hydra.run.dir / hydra.sweep.dir"
        )
    raise RunDirError(
        f"{run_dir}: already holds a completed run with a different config; "
        "choose another hydra.run.dir / hydra.sweep.dir"
    )


def _raise_interrupted(signum, frame):
    raise Interrupted(signal.Signals(signum).name)


def train(cfg: DictConfig) -> dict:
    """One run: check the config, guard the directory, run, write summary.json last."""
    config: TrainConfig = OmegaConf.to_object(cfg)  # range checks run here, before any work
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    done = guard_completed_run(run_dir, cfg, config.resume)
    if done is not None:
        return done
    stale = run_dir / "summary.json.tmp"
    stale.unlink(missing_ok=True)
    previous = signal.signal(signal.SIGTERM, _raise_interrupted)
    try:
        summary = run_experiment(config, run_dir)
    except (KeyboardInterrupt, Interrupted) as ex:
        name = ex.args[0] if isinstance(ex, Interrupted) else "SIGINT"
        print(
            f"corridor-rl: interrupted by {name}; partial results (no summary.json) in {run_dir}",
            file=sys.stderr,
        )
        raise SystemExit(130 if name == "SIGINT" else 143) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    summary["config"] = comparable_config(cfg)
    summary["hydra_files"] = hydra_files(run_dir)
    write_summary(run_dir / "summary.json", summary)
    return summary


register_configs()
hydra_main = hydra.main(version_base="1.3", config_path=str(find_conf_dir()), config_name="config")(
    train
)
