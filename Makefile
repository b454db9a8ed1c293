# Every target sets up .venv itself, so a fresh clone needs only `make run` or `make test`.
PY := .venv/bin/python
VENV_STAMP := .venv/.installed
export PYTHONHASHSEED := 0

.PHONY: setup peers run smoke test test-wheel test-slurm test-peers soak lint bench study study-peers clean

setup: $(VENV_STAMP)

$(VENV_STAMP): pyproject.toml
	python3 -m venv .venv
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(VENV_STAMP)

# The `peers` extra (Stable-Baselines3 and torch) in the same venv. torch==2.13.0 first: pip's
# find-links (/opt/wheels) holds its CPU build, which it prefers (2.13.0+cpu) over PyPI's CUDA
# one; Stable-Baselines3 then takes the torch it finds.
PEERS_STAMP := .venv/.peers-installed

peers: $(PEERS_STAMP)

$(PEERS_STAMP): $(VENV_STAMP)
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev,peers]'
	touch $(PEERS_STAMP)

# The same layout Hydra uses for a plain `corridor-rl train`, fixed here so the plot finds the run.
RUN_DIR := outputs/runs/$(shell date +%Y-%m-%d)/$(shell date +%H-%M-%S)

run: setup
	.venv/bin/corridor-rl train hydra.run.dir=$(RUN_DIR)
	.venv/bin/corridor-rl plot $(RUN_DIR) --out $(RUN_DIR)/plots

smoke: setup
	.venv/bin/corridor-rl train +experiment=smoke

# Two workers (pytest-xdist), each test module on one of them, so that a module's shared runs are
# made once.
test: setup
	$(PY) -m pytest -q -n 2 --dist loadscope

# The wheel built from this tree, installed into a directory of its own and run from another one
# (its kernels compile afresh there, which is most of its minute).
test-wheel: setup
	$(PY) -m pytest -q -m wheel

# The tests marked slurm, on a one-node SLURM cluster stood up on this machine and taken down
# after (needs root; installs slurm-wlm, munge, slurmdbd and MariaDB with apt where missing).
test-slurm: setup
	scripts/slurm_cluster.sh $(PY) -m pytest -q -m slurm

# The tests marked peers: a smoke run of each peer, determinism, the buffer, the files.
test-peers: peers
	$(PY) -m pytest -q -m peers

soak: setup
	$(PY) -m pytest -q -m slow

lint: setup
	.venv/bin/ruff check .
	.venv/bin/ruff format --check .

bench: setup
	$(PY) scripts/bench.py

# The study (docs/study.md): the sweeps scripts/study.yaml lists, two at a time on half the cores
# each (completed runs kept), then the report from scripts/study.md.j2.
study: setup
	$(PY) scripts/study.py

# The study's peers section (docs/study.md §10): the peers' sweeps of scripts/study.yaml two at a
# time, resuming (completed runs kept), with a progress bar over each sweep's runs; then the
# section and README's headline rows. `make study-peers PEERS=peers_sac` runs only that sweep.
PEERS ?= peers
study-peers: peers
	$(PY) scripts/study.py --only $(PEERS)

# Also numba's in-tree cache: it never removes the files of a kernel whose line has moved, so
# a checkout that edits kernels.py gathers stale ones (the next run compiles afresh).
clean:
	rm -rf .venv build *.egg-info .pytest_cache .ruff_cache corridor_rl/__pycache__/compile-locks
	find corridor_rl -path '*/__pycache__/*' \( -name '*.nbi' -o -name '*.nbc' -o -name '*.nbi.lock' \) -delete
