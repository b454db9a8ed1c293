"""Tab completion of every `corridor-rl` command (argcomplete), Hydra's overrides included.

`corridor-rl completion bash >> ~/.bashrc` installs it; the shell then calls `corridor-rl`
with argcomplete's environment variables at each Tab, and `main` answers from the one parser
(cli/parser.py) before doing anything else. The overrides of `train` and `tune` are completed
here: the groups and their choices from the config files, every key of the config composed
from the overrides already typed (`agent=dqn agent.` offers DQN's keys), and tune's settings.
"""

from __future__ import annotations

import sys

from corridor_rl.common.conf_dir import find_conf_dir, group_options

PRESETS = ("experiment", "sweep")
HYDRA_KEYS = ("hydra.run.dir=", "hydra.sweep.dir=", "hydra/launcher=")
INSTALL = "pip install 'corridor-rl[completion]'"


def autocomplete(parser) -> None:
    """Answer the shell's completion request and exit (argcomplete exits the process)."""
    try:
        import argcomplete
    except ImportError:
        sys.exit(0)  # no completions rather than an error inside the user's shell
    argcomplete.autocomplete(parser)


def run(args) -> int:
    from corridor_rl.cli.args import fail

    try:
        import argcomplete
    except ImportError:
        return fail(f"completion needs argcomplete: {INSTALL}")
    print(argcomplete.shellcode(["corridor-rl"], shell=args.shell), end="")
    return 0


def complete_overrides(prefix: str, parsed_args=None, **kwargs) -> list[str]:
    """The overrides that continue `prefix`, given the ones already on the command line."""
    typed = list(getattr(parsed_args, "overrides", None) or [])
    command = getattr(parsed_args, "command", "train")
    options = group_options()
    if command != "tune":
        options.pop("tune", None)
    key, eq, _ = prefix.partition("=")
    group = key.lstrip("+~")
    if eq and group in options:
        return [f"{key}={name}" for name in options[group] if f"{key}={name}".startswith(prefix)]
    if eq:
        return []
    candidates = [f"+{g}=" if g in PRESETS else f"{g}=" for g in options]
    candidates += ["+sweep", *HYDRA_KEYS, "--multirun", "--cfg", "--info", "--help"]
    if command == "tune":
        candidates += tune_keys()
    if "." in prefix or not any(c.startswith(prefix) for c in candidates):
        candidates += config_keys([t for t in typed if "=" in t and not t.startswith("-")])
    return sorted(c for c in candidates if c.startswith(prefix))


def config_keys(overrides: list[str]) -> list[str]:
    """`KEY=` for every leaf of the config composed from `overrides` (Hydra's public compose
    API); none when the overrides do not compose."""
    from hydra import compose, initialize_config_dir
    from omegaconf import DictConfig

    from corridor_rl.run.config import register_configs

    register_configs()
    experiment = [o for o in overrides if not o.lstrip("+").startswith(("tune", "hydra", "sweep"))]
    try:
        with initialize_config_dir(str(find_conf_dir()), version_base="1.3"):
            cfg = compose("config", overrides=experiment)
    except Exception:  # a half-typed or wrong override: no keys to offer, no error in the shell
        return []
    keys = []

    def walk(node, path):
        for name in node:
            value = node._get_node(name)
            full = f"{path}{name}"
            if isinstance(value, DictConfig) and len(value):
                walk(value, f"{full}.")
            else:
                keys.append(f"{full}=")

    walk(cfg, "")
    return keys


def tune_keys() -> list[str]:
    """`tune.KEY=` for each setting of a search: TuneConfig's, and tune.submit's."""
    import dataclasses

    from corridor_rl.run.tune.config import SubmitConfig, TuneConfig

    keys = [f"tune.{f.name}=" for f in dataclasses.fields(TuneConfig) if f.name != "submit"]
    return keys + [f"tune.submit.{f.name}=" for f in dataclasses.fields(SubmitConfig)]
