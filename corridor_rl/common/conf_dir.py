"""Where the config files are, and which choices each config group offers, read from the files
alone: cheap enough for `--help` and tab completion, which must not start Hydra."""

from __future__ import annotations

from pathlib import Path


def find_conf_dir() -> Path:
    """`conf/` ships inside the installed package; in a source checkout it sits beside it, and
    corridor_rl/conf links to it (a checkout without links finds it beside)."""
    here = Path(__file__).resolve().parent.parent  # the package, corridor_rl/
    for candidate in (here / "conf", here.parent / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate.resolve()
    raise FileNotFoundError(f"no conf/config.yaml beside {here}: the installation is broken")


def group_options(conf_dir: Path | None = None) -> dict[str, list[str]]:
    """Each config group (conf/GROUP/) and its choices, the files' names; a leading `_` marks a
    file that is not a choice. The `base_*` schemas live in Hydra's ConfigStore, not here."""
    conf_dir = find_conf_dir() if conf_dir is None else conf_dir
    return {
        group.name: sorted(p.stem for p in group.glob("*.yaml") if not p.stem.startswith("_"))
        for group in sorted(conf_dir.iterdir())
        if group.is_dir() and not group.name.startswith(("_", "."))
    }


def default_choices(conf_dir: Path | None = None) -> dict[str, str]:
    """The choice config.yaml's defaults list makes for each group (`agent: hedger`, ...)."""
    conf_dir = find_conf_dir() if conf_dir is None else conf_dir
    chosen, in_defaults = {}, False
    for line in (conf_dir / "config.yaml").read_text(encoding="utf-8").splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if not line.startswith(" "):
            in_defaults = line.startswith("defaults:")
        elif in_defaults and line.strip().startswith("- ") and ":" in line:
            key, _, value = line.strip()[2:].partition(":")
            chosen[key.strip()] = value.split("#")[0].strip()
    return chosen
