"""How the code is put together, where a mistake would not show in any single result: every
compiled function in one file (numba's cache), narrow kernel signatures, defaults in one place,
one schema for what a run writes."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from numba.core.registry import CPUDispatcher
from omegaconf import OmegaConf

import corridor_rl
from corridor_rl import kernels
from corridor_rl.common import schema
from corridor_rl.learn.registry import AGENT_CONFIGS
from corridor_rl.run.app import find_conf_dir
from corridor_rl.run.config import GROUPS, TrainConfig, register_configs

MAX_KERNEL_ARGS = 8


def dispatchers():
    """Every numba-compiled function reachable from a corridor_rl module, by (module, name)."""
    found = {}
    for info in pkgutil.walk_packages(corridor_rl.__path__, "corridor_rl."):
        if info.name.startswith("corridor_rl.conf"):
            continue
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher):
                found[(value.py_func.__module__, value.py_func.__qualname__)] = value
    return found


def test_every_compiled_function_lives_in_kernels():
    # numba's cache checks only the file that defines a function: a kernel in another file that
    # called into kernels.py (or the other way round) could run stale compiled code.
    found = dispatchers()
    assert len(found) > 20
    assert {module for module, _ in found} == {"corridor_rl.kernels"}


def test_no_kernel_takes_more_than_a_handful_of_arguments():
    widths = {name: len(inspect.signature(d.py_func).parameters) for (_, name), d in
              dispatchers().items()}  # fmt: skip
    assert max(widths.values()) <= MAX_KERNEL_ARGS, widths


def test_yaml_files_set_no_defaults_of_their_own():
    # The dataclasses hold every default: the default composition is exactly TrainConfig().
    with initialize_config_dir(config_dir=str(find_conf_dir()), version_base="1.3"):
        cfg = compose(config_name="config")
    assert OmegaConf.to_container(cfg) == OmegaConf.to_container(OmegaConf.structured(TrainConfig))
    assert OmegaConf.to_object(cfg) == TrainConfig()


def test_each_group_is_registered_as_base_group():
    register_configs()
    repo = ConfigStore.instance().repo
    for group in GROUPS:
        assert f"base_{group}.yaml" in repo[group]
    for name in AGENT_CONFIGS:
        assert f"base_{name}.yaml" in repo["agent"]
    conf = find_conf_dir()
    for group in (*GROUPS, "agent"):
        for path in (conf / group).glob("*.yaml"):
            defaults = OmegaConf.load(path).get("defaults", [])
            assert any(str(d).startswith("base_") for d in defaults), path


def test_reason_names_follow_the_kernels_codes():
    assert schema.REASONS[kernels.OK] == "ok"
    assert schema.REASONS[kernels.TOO_FEW] == "too_few"
    assert schema.REASONS[kernels.SINGULAR] == "singular"
    assert schema.REASONS[kernels.OUTSIDE_HULL] == "outside_hull"
    assert schema.REASONS[kernels.OUT_OF_BOUNDS] == "out_of_bounds"


def test_final_steps_is_the_mean_over_the_last_three_evaluations_episodes():
    rounds = [0, 0, 5, 5, 10, 10, 15, 15]
    steps = [900, 800, 300, 100, 80, 90, 70, 75]
    assert schema.final_steps(rounds, steps) == pytest.approx(np.mean([300, 100, 80, 90, 70, 75]))
    assert schema.final_steps([0, 0], [10, 20]) == 15.0  # fewer evaluations: all of them


def test_the_agent_group_holds_several_kinds(tmp_path, monkeypatch):
    # A second agent kind, registered like HEDGER: `agent=<name>` composes its own schema, with
    # its own keys checked, and HEDGER's keys are unknown there.
    import dataclasses
    import shutil

    from corridor_rl.common.checks import ConfigError
    from corridor_rl.run import config as cfgmod

    @dataclasses.dataclass
    class OtherConfig:
        name: str = "other"
        bins: int = 10

    from corridor_rl.learn import registry

    monkeypatch.setitem(cfgmod.AGENT_CONFIGS, "other", OtherConfig)
    # what it declares: the action spaces it takes (the config check reads them)
    kind = registry.AgentKind(OtherConfig, lambda c, env, s: None, lambda c: ("discrete",))
    monkeypatch.setitem(registry.AGENTS, "other", kind)
    register_configs()
    conf = tmp_path / "conf"
    shutil.copytree(find_conf_dir(), conf)
    (conf / "agent" / "other.yaml").write_text("defaults:\n  - base_other\n  - _self_\n")
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        built = cfgmod.build(
            compose(config_name="config", overrides=["agent=other", "agent.bins=4"])
        )
        assert built.agent == OtherConfig(bins=4)
        with pytest.raises(ConfigError, match="allowed keys in agent: name, bins"):
            cfgmod.build(compose(config_name="config", overrides=["agent=other", "+agent.alpha=1"]))
        assert cfgmod.build(compose(config_name="config")).agent == cfgmod.HedgerConfig()
    saved = OmegaConf.create({"agent": {"name": "other", "bins": 3}})
    assert OmegaConf.to_object(cfgmod.structured(saved)).agent == OtherConfig(bins=3)
