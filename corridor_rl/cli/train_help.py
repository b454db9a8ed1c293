"""`corridor-rl train --help`, from the config files alone (no Hydra, no numba): the groups a
user picks from with their choices and defaults, the presets, and Hydra's flags that still
work. The composed config itself is `corridor-rl train --cfg job`."""

from __future__ import annotations

import textwrap

from corridor_rl.common.conf_dir import default_choices, group_options

PRESETS = ("experiment", "sweep")  # added with +GROUP=NAME; nothing is chosen by default
NOT_TRAINS = ("tune",)  # conf/tune/ is `corridor-rl tune tune=NAME`'s


def wants_help(overrides: list[str]) -> bool:
    return any(a in ("-h", "--help") for a in overrides)


def refuse_hydra_completion(overrides: list[str]) -> str | None:
    """Hydra's own completion calls `corridor-rl -sc ...`, which is not a command: point to
    ours instead."""
    if any(
        a in ("-sc", "--shell-completion") or a.startswith("--shell-completion=") for a in overrides
    ):
        return (
            "train: --shell-completion is Hydra's, which cannot call back into corridor-rl; "
            "use: corridor-rl completion bash >> ~/.bashrc"
        )
    return None


def train_help() -> str:
    options, chosen = group_options(), default_choices()
    lines = [
        "usage: corridor-rl train [OVERRIDES ...]",
        "",
        *textwrap.wrap(
            "Run the experiment (docs/design.md), a Hydra app: every OVERRIDE is KEY=VALUE "
            "(agent.alpha=0.5), GROUP=NAME (agent=tabular), +PRESET=NAME or a Hydra flag. Every "
            "key and its default: docs/configuration.md, or `corridor-rl train --cfg job` (the "
            "composed config, without running).",
            width=100,
        ),
        "",
        "config groups (GROUP=NAME; the default in brackets):",
    ]
    for group, names in options.items():
        if group in PRESETS or group in NOT_TRAINS:
            continue
        lines += wrapped(f"  {group}=", names, chosen.get(group))
    lines += ["", "presets (+GROUP=NAME; none by default):"]
    for group in PRESETS:
        lines += wrapped(f"  +{group}=", options.get(group, []), None)
    lines += [
        "",
        "  +sweep alone is +sweep=default: the 10-seed sweep, on every core (joblib)",
        "",
        "Hydra's flags:",
        "  -m, --multirun    a sweep over comma-separated values (seed=0,1,2)",
        "  --cfg job|hydra|all   print the composed config and stop (--resolve: resolved)",
        "  --info            what Hydra composed from where",
        "  --hydra-help      Hydra's own help",
        "  hydra.run.dir=DIR, hydra.sweep.dir=DIR   where a run or a sweep writes",
        "",
    ]
    return "\n".join(lines)


def wrapped(head: str, names: list[str], default: str | None) -> list[str]:
    shown = [f"[{n}]" if n == default else n for n in names]
    text = head + ", ".join(shown)
    return textwrap.wrap(
        text, width=100, subsequent_indent=" " * (len(head)), break_on_hyphens=False
    )
