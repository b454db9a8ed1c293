"""numba's on-disk cache when two processes save two signatures of one function at once
(kernels.lock_cache_saves): without a lock numba can give both the same data file, and
the index then points one signature at the other's code.

Two processes compile f(int) and f(float) of a throwaway module into one cache, timed (by
delays inside numba's own steps) so that without the lock the float entry ends up holding the
int code; a third process then loads both from the cache and must get their own answers."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytest.importorskip("fcntl")

SAVER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from numba.core import caching

    role, marks, locked = sys.argv[1], Path(sys.argv[2]), sys.argv[3] == "locked"
    other = {"int": "float", "float": "int"}[role]
    load_index, save_index, save_data = (
        caching.IndexDataCacheFile._load_index,
        caching.IndexDataCacheFile._save_index,
        caching.IndexDataCacheFile._save_data,
    )

    def index_read(self):
        found = load_index(self)
        (marks / role).touch()  # read the index: wait (2 s at most) until the other has too
        for _ in range(200):
            if (marks / other).exists():
                break
            time.sleep(0.01)
        return found

    def index_written(self, overloads):
        time.sleep(0.3 if role == "float" else 0.0)  # the float index is written last
        save_index(self, overloads)

    def data_written(self, name, data):
        time.sleep(0.6 if role == "int" else 0.0)  # the int data is written last
        save_data(self, name, data)

    caching.IndexDataCacheFile._load_index = index_read
    caching.IndexDataCacheFile._save_index = index_written
    caching.IndexDataCacheFile._save_data = data_written
    if locked:
        from corridor_rl.kernels import lock_cache_saves

        lock_cache_saves()
    import throwaway

    throwaway.f(1 if role == "int" else 1.5)
    """
)

MODULE = textwrap.dedent(
    """
    from numba import njit

    @njit(cache=True)
    def f(x):
        return x + 1
    """
)


def fill_cache(tmp_path: Path, locked: bool) -> tuple[str, str]:
    """The two savers at once, then f(1) and f(1.5) from the cache in a third process."""
    (tmp_path / "throwaway.py").write_text(MODULE)
    marks = tmp_path / "marks"
    marks.mkdir()
    env = {
        "PYTHONPATH": f"{tmp_path}:{Path(__file__).parents[1]}",
        "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
    }
    mode = "locked" if locked else "unlocked"
    savers = []
    for role in ("int", "float"):
        savers.append(
            subprocess.Popen([sys.executable, "-c", SAVER, role, str(marks), mode], env=env)
        )
        time.sleep(0.05)
    assert [p.wait(timeout=120) for p in savers] == [0, 0]
    loads = "import throwaway; print(throwaway.f(1), throwaway.f(1.5))"
    out = subprocess.run(
        [sys.executable, "-c", loads], env=env, capture_output=True, text=True, timeout=120
    )
    return out.stdout.split() if out.returncode == 0 else ("crashed", out.stderr[-200:])


def test_two_processes_saving_two_signatures_at_once_keep_each_its_own_code(tmp_path):
    assert fill_cache(tmp_path, locked=True) == ["2", "2.5"]
