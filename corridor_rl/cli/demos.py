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
    return None


def made_out_folder(path: Path) -> str | None:
    """--out's folder, made where it is missing, as train and plot make theirs (README's
    `drive --out demos/me.npz` works outside the checkout); why not, if it cannot be."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as ex:
        return f"--out {path}: {path.parent} cannot be made ({ex.strerror or ex})"
    return None


def refuse_existing(path: Path, force: bool) -> None:
    from corridor_rl.common.checks import ConfigError

    problem = out_refusal(path, force) or made_out_folder(path)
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
    """The episodes of a file or folder, and the corridor(s) they were recorded in as a run's
    check sees them: a folder mixing corridors lists each, since a run refuses such a folder."""
    from corridor_rl.learn.demos import corridors, load_path

    demos = load_path(path)
    groups = corridors(demos)
    envs = dict(demos.files)
    count = len(demos.episodes)
    print(f"{path}: {count} episode{'' if count == 1 else 's'}; source: {demos.source}")
    if len(groups) == 1:
        print(f"corridor: {corridor_text(groups[0][0])}")
    for n, (env, files) in enumerate(groups, 1):
        if len(groups) > 1:
            print(f"corridor {n}: {corridor_text(env)}: {files_text(files, demos.episodes)}")
        extra = recorded_with([envs.get(f, env) for f in files])
        if extra:
            print(f"{'  ' if len(groups) > 1 else ''}recorded with: {extra}")
    if len(groups) > 1:
        print(
            f"{len(groups)} corridors: a run can use only one corridor's files (it refuses this "
            "folder); give teacher.path a folder of one corridor's files and train with its "
            "env.KEY=VALUE above"
        )
    print("| episode | steps | goal | start heading (deg) |")
    print("| ---: | ---: | :---: | ---: |")
    for k, d in enumerate(demos.episodes):
        heading = math.degrees(d.start[2])
        print(f"| {k} | {d.steps} | {'yes' if d.success else 'no'} | {heading:.1f} |")
    for n, (env, files) in enumerate(groups, 1):
        episodes = [d for d in demos.episodes if len(groups) == 1 or d.origin in files]
        summary = corridor_summary(episodes, env)
        if summary:
            print(f"corridor {n}: {summary}" if len(groups) > 1 else summary)
    return 0


def corridor_text(env: dict) -> str:
    """The env.KEY=VALUE that select a recorded corridor: its keys a run compares (with
    corridor_differences, as the run's check does) that differ from the defaults."""
    from corridor_rl.learn.demos import corridor_differences, env_record
    from corridor_rl.sim.config import EnvConfig

    diffs = corridor_differences(env, env_record(EnvConfig()))
    return ", ".join(f"env.{k}={v}" for k, v, _ in diffs) or "the default corridor"


def recorded_with(envs: list[dict]) -> str | None:
    """The keys a run does not compare (its own values apply), where the files differ from the
    defaults: shown apart, so that nobody takes them for the corridor."""
    from corridor_rl.learn.demos import POSE_NEUTRAL_KEYS, env_record
    from corridor_rl.sim.config import EnvConfig

    default = env_record(EnvConfig())
    parts = []
    for key in POSE_NEUTRAL_KEYS:
        values = list(dict.fromkeys(env[key] for env in envs if key in env))  # each once
        if any(v != default[key] for v in values):
            parts.append(f"env.{key}=" + " or ".join(str(v) for v in values))
    if not parts:
        return None
    return f"{', '.join(parts)} (not part of the corridor: a run uses its own)"


def files_text(files: list[str], episodes) -> str:
    """Each file by name with the table's numbers of its episodes."""
    rows = {}
    for k, d in enumerate(episodes):
        rows.setdefault(d.origin, []).append(k)
    spans = []
    for f in files:
        ks = rows.get(f, [])
        span = f"episode {ks[0]}" if len(ks) == 1 else f"episodes {ks[0]}-{ks[-1]}"
        spans.append(f"{Path(f).name} ({span})")
    return ", ".join(spans)


def corridor_summary(episodes, env: dict) -> str | None:
    """episode_summary in a recorded corridor; None if this version cannot build it."""
    from corridor_rl.sim.config import EnvConfig

    try:
        env_cfg = EnvConfig(**{k: v for k, v in env.items() if k in EnvConfig.__dataclass_fields__})
        return episode_summary(episodes, env_cfg)
    except (TypeError, ValueError):
        return None  # a corridor this version cannot build: the table says enough
