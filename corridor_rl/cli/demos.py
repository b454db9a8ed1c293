"""`corridor-rl demos record|show`: demonstration files from a controller, and what is in one.

`record` writes the same file `corridor-rl drive` does, driven by the scripted or the supplied
controller (optionally with noise), so that demonstrations exist without a person and can be
compared with human ones. Mistakes end in one line on stderr and exit code 2.
"""

from __future__ import annotations

import math
from pathlib import Path

from corridor_rl.cli.args import fail, parse
from corridor_rl.cli.parser import command_parser


def env_config(overrides: list[str]):
    """An EnvConfig from `env.KEY=VALUE` arguments (the defaults otherwise), checked."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from corridor_rl.common.checks import ConfigError, config_error_from
    from corridor_rl.sim.config import EnvConfig

    bad = [o for o in overrides if not o.startswith("env.") or "=" not in o]
    if bad:
        raise ConfigError(None, None, f"{bad[0]!r}: corridor settings are env.KEY=VALUE")
    try:
        base = OmegaConf.structured(EnvConfig)
        merged = OmegaConf.merge(base, OmegaConf.from_dotlist([o[4:] for o in overrides]))
        return OmegaConf.to_object(merged)
    except ConfigError as ex:
        raise ConfigError(None, None, str(ex)) from None
    except OmegaConfBaseException as ex:
        err = config_error_from(ex, [o[4:] for o in overrides])
        raise ConfigError(None, None, f"env.{err}") from None


def out_refusal(path: Path, force: bool, suffixes=(".npz",)) -> str | None:
    """Why --out cannot be written (None if it can), for drive, demos record and animate to say
    before any work. A folder is refused even with --force: the final rename onto it would fail
    only after the episodes were driven or the frames drawn, so --force cannot help there."""
    kinds = " or ".join(suffixes)
    if path.is_dir():
        return f"--out {path}: is a folder; give a file path ({kinds})"
    if path.suffix not in suffixes:
        return f"--out {path}: must end in {kinds}"
    if path.exists() and not force:
        return f"{path}: exists; choose another --out, or pass --force"
    if not path.parent.is_dir():
        return f"--out {path}: no such folder {path.parent}"
    return None


def refuse_existing(path: Path, force: bool) -> None:
    from corridor_rl.common.checks import ConfigError

    problem = out_refusal(path, force)
    if problem:
        raise ConfigError(None, None, problem)


def demos_command(argv: list[str]) -> int:
    args = parse(command_parser("demos"), argv)
    return args if isinstance(args, int) else run(args)


def run(args) -> int:
    from corridor_rl.common.checks import ConfigError
    from corridor_rl.learn.demos import DemoError

    try:
        if args.action == "record":
            return record(args)
        return show(args.file)
    except (ConfigError, DemoError) as ex:
        return fail(str(ex))


def record(args) -> int:
    import numpy as np

    from corridor_rl.common.checks import ConfigError
    from corridor_rl.learn.demos import DemoSet, env_record, record_episode, save
    from corridor_rl.learn.teachers import Noisy, Scripted, Supplied
    from corridor_rl.sim.env import CorridorEnv

    if not (math.isfinite(args.noise) and 0 <= args.noise <= 1):
        raise ConfigError("--noise", args.noise, "must be in [0, 1]")
    env_cfg = env_config(args.env)
    refuse_existing(args.out, args.force)
    teacher = Scripted() if args.teacher == "scripted" else Supplied()
    if args.noise > 0:
        teacher = Noisy(teacher, args.noise)
    source = teacher.name if args.noise > 0 else f"{teacher.name} controller"
    env_seed, policy_seed = np.random.SeedSequence(args.seed).spawn(2)
    env = CorridorEnv.from_config(env_cfg)
    env.reset(seed=int(env_seed.generate_state(1)[0]))
    rng = np.random.default_rng(policy_seed)
    episodes = [
        record_episode(env, lambda pose: teacher.action(pose, env.geometry, rng))
        for _ in range(args.episodes)
    ]
    save(args.out, DemoSet(episodes, env_record(env_cfg), f"{source} (not a person)"))
    print(f"wrote {args.out}: {len(episodes)} episodes by the {source}, seed {args.seed}")
    print(episode_summary(episodes, env_cfg))
    return 0


def episode_summary(episodes, env_cfg) -> str:
    """How many reached the goal, and how long those took against the optimum."""
    from corridor_rl.sim.env import CorridorEnv, optimal_steps

    won = [d.steps for d in episodes if d.success]
    head = f"{len(won)} of {len(episodes)} reached the goal"
    if not won:
        return head
    opt = optimal_steps(CorridorEnv.from_config(env_cfg).geometry, env_cfg.start_y)
    mean = sum(won) / len(won)
    return (
        f"{head}, in {mean:.1f} steps on average ({mean / opt:.2f}x the optimum {opt}; "
        f"min {min(won)}, max {max(won)})"
    )


def show(path: Path) -> int:
    from corridor_rl.learn.demos import load_path
    from corridor_rl.sim.config import EnvConfig

    demos = load_path(path)
    print(f"{path}: {len(demos.episodes)} episodes; source: {demos.source}")
    changed = {
        k: v
        for k, v in demos.env.items()
        if k in EnvConfig.__dataclass_fields__ and v != getattr(EnvConfig(), k)
    }
    corridor = ", ".join(f"env.{k}={v}" for k, v in changed.items()) or "the default corridor"
    print(f"corridor: {corridor}")
    print("| episode | steps | goal | start heading (deg) |")
    print("| ---: | ---: | :---: | ---: |")
    for k, d in enumerate(demos.episodes):
        heading = math.degrees(d.start[2])
        print(f"| {k} | {d.steps} | {'yes' if d.success else 'no'} | {heading:.1f} |")
    try:
        env_cfg = EnvConfig(
            **{k: v for k, v in demos.env.items() if k in EnvConfig.__dataclass_fields__}
        )
        print(episode_summary(demos.episodes, env_cfg))
    except (TypeError, ValueError):
        pass  # a corridor this version cannot build: the table says enough
    return 0
