"""The wheel a user installs: every config file and the licence in it, built without a warning
of the project's own (setuptools names an unlisted config group in a BuildBackendWarning), and
the editable install of `make setup` without one either."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import tomllib

import corridor_rl

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, str]:
    """The wheel built from this checkout, and what the build printed."""
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-v",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            out,
            ROOT,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    (wheel,) = out.glob("corridor_rl-*.whl")
    return wheel, proc.stdout + proc.stderr


def test_the_wheel_holds_every_config_file_and_the_licence(built):
    wheel, _ = built
    names = set(zipfile.ZipFile(wheel).namelist())
    configs = sorted(
        p.relative_to(ROOT / "conf").as_posix() for p in (ROOT / "conf").rglob("*.yaml")
    )
    assert len(configs) > 40
    missing = [c for c in configs if f"corridor_rl/conf/{c}" not in names]
    assert not missing, f"not in the wheel: {missing}"
    licences = [n for n in names if n.endswith(".dist-info/licenses/LICENSE")]
    assert licences, sorted(n for n in names if "dist-info" in n)
    text = zipfile.ZipFile(wheel).read(licences[0]).decode()
    assert text == (ROOT / "LICENSE").read_text() and text.startswith("MIT License")


def test_the_build_prints_no_warning_about_the_package(built):
    _, output = built
    warnings = [s for s in output.splitlines() if "warning" in s.lower()]
    ours = [s for s in warnings if "byte-compiling is disabled" not in s]  # pip's own choice
    assert not ours, "\n".join(ours)


def test_every_config_group_is_a_listed_package():
    """A new folder under conf/ must be listed in pyproject.toml, or it ships with a warning."""
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    groups = {p.name for p in (ROOT / "conf").iterdir() if p.is_dir()}
    listed = {p.rpartition(".")[2] for p in tool["packages"] if p.startswith("corridor_rl.conf.")}
    assert listed == groups
    assert set(tool["package-data"]) == {
        "corridor_rl.conf",
        *(f"corridor_rl.conf.{g}" for g in groups),
    }


def test_the_version_is_written_once():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" not in meta and "version" in meta["dynamic"]
    from importlib.metadata import version

    assert version("corridor-rl") == corridor_rl.__version__


EDITABLE_BUILD = """
import sys, warnings
from setuptools import build_meta
from setuptools.warnings import SetuptoolsWarning
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    build_meta.build_editable(sys.argv[1])
for w in caught:
    if issubclass(w.category, SetuptoolsWarning):
        print(f"warned {w.category.__name__}: {str(w.message).splitlines()[0]}")
"""


def test_the_editable_install_of_make_setup_warns_of_nothing(tmp_path):
    """`make setup` installs this checkout in editable mode: setuptools warns ("Editable
    installation ... folders with the same name as your package") unless the layout is flat."""
    proc = subprocess.run(
        [sys.executable, "-c", EDITABLE_BUILD, str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert [line for line in proc.stdout.splitlines() if line.startswith("warned ")] == []
    (wheel,) = tmp_path.glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    pth = [n for n in names if n.endswith(".pth")]
    assert [zipfile.ZipFile(wheel).read(n).decode().strip() for n in pth] == [str(ROOT)]
