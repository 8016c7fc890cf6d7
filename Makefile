# Quick start: `make train` (trains scene A with the subtask reward on CPU) and `make test`.
# Each target creates the virtual environment it needs from a fresh clone.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
export JAX_COMPILATION_CACHE_DIR ?= $(CURDIR)/.jax_cache
export JAX_PLATFORMS ?= cpu

.PHONY: venv venv-mplib test test-fast test-profile test-cpu-profile train bench clean

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), f"Python >= 3.11 needed, found {sys.version}"'
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

# mplib (the planner comparison's compiled anchor) needs numpy<2, which JAX cannot share: its
# own environment (mjxreward.planners.mplib_adapter). make test builds it when the registry
# has it; without it, the tests that run mplib are skipped and say why.
MPLIB_VENV ?= .venv-mplib
venv-mplib: $(MPLIB_VENV)/.installed

$(MPLIB_VENV)/.installed:
	$(PYTHON) -m venv $(MPLIB_VENV)
	$(MPLIB_VENV)/bin/python -m pip install --quiet "mplib==0.2.1" "numpy<2"
	touch $@

# Notebooks first: the longest items start early, the many short doctests fill the tail.
SUITE := -n 2 --dist loadgroup -q --nbmake --nbmake-timeout=1800 notebooks tests mjxreward

# Prints its wall time at the end (and keeps pytest's exit status). Bytecode is written even
# where PYTHONDONTWRITEBYTECODE is set: the suite starts about a hundred Python processes,
# and each would compile the package's sources again (pytest its rewritten tests too).
test: venv
	@$(MAKE) --no-print-directory venv-mplib || echo "no mplib environment: the mplib tests are skipped"
	@start=$$(date +%s); \
	env -u PYTHONDONTWRITEBYTECODE $(PY) -m pytest --durations=15 $(SUITE); \
	status=$$?; echo "make test: $$(( $$(date +%s) - start )) s wall, pytest exit status $$status"; exit $$status

# Where the suite's time goes (tests/suite_profile.py): `make test`'s pytest command with a cold
# compilation cache, each test's phases and each XLA compile (cache hit or miss) recorded
# into runs/suite-profile, then the tables (busy time per worker, per file, per test; compile
# time per module and per test). For work on the suite's time, not for CI.
PROFILE := $(CURDIR)/runs/suite-profile
test-profile: venv
	@rm -rf $(PROFILE)
	-SUITE_PROFILE_DIR=$(PROFILE) JAX_COMPILATION_CACHE_DIR=$(PROFILE)/jax_cache PYTHONPATH=$(CURDIR)/tests \
	  $(PY) -m pytest -p suite_profile $(SUITE)
	$(PY) tests/suite_profile.py $(PROFILE)

# What the suite's CPU does besides compiling (tests/cpu_profile.py): `make test`'s pytest
# command with a cold compilation cache under py-spy, which samples every process the suite
# starts, into runs/cpu-profile; then the CPU seconds per activity (lowering, vmap batching,
# tracing, imports), per kind of process and per test. Installs py-spy into the venv. For
# work on the suite's time, not for CI; never beside another run.
CPU_PROFILE := $(CURDIR)/runs/cpu-profile
test-cpu-profile: venv
	@rm -rf $(CPU_PROFILE) && mkdir -p $(CPU_PROFILE)
	$(PY) -m pip install --quiet py-spy
	-JAX_COMPILATION_CACHE_DIR=$(CPU_PROFILE)/jax_cache $(VENV)/bin/py-spy record --subprocesses -r 25 \
	  -f raw -o $(CPU_PROFILE)/samples.txt -- $(PY) -m pytest $(SUITE)
	$(PY) tests/cpu_profile.py $(CPU_PROFILE)/samples.txt

# The edit loop: the rewards, statistics, layout, docs and scene tests and every doctest,
# none of which trains. CI runs the full `make test`.
FAST := tests/test_rewards.py tests/test_stats.py tests/test_layout.py tests/test_docs.py \
	tests/test_curriculum.py tests/test_heldout.py tests/test_scenes.py tests/test_plots.py \
	tests/test_render.py tests/test_workspace.py tests/test_bench.py tests/test_landscape.py \
	tests/test_notebooks_clean.py mjxreward
test-fast: venv
	@start=$$(date +%s); \
	$(PY) -m pytest -n 2 -q $(FAST); \
	status=$$?; echo "make test-fast: $$(( $$(date +%s) - start )) s wall, pytest exit status $$status"; exit $$status

# Two XLA CPU devices (one per core) shard the two seeds: 1.47x the training steps/s of one.
# The setting (subtask reward, n = 3, PPO) is chosen in docs/protocol.md ("The quick
# start's setting"); the paper's SA setting is --reward sa --reward-param sequence_length=9.
# PPO at its preset (one minibatch since 2026-12-23, after the quick start's fresh-seed
# check was rerun with it: docs/results.md, "The quick start on fresh seeds").
train: venv
	XLA_FLAGS="$(XLA_FLAGS) --xla_force_host_platform_device_count=2" $(VENV)/bin/mjxreward train --scene A --reward subtask --reward-param sequence_length=3 --algorithm ppo --seeds 2 --out runs/quickstart
	$(VENV)/bin/mjxreward render runs/quickstart --out runs/quickstart/rollout.gif --width 320 --height 240 \
	  || echo "no video: rendering needs EGL or OSMesa (docs/install.md)"

bench: venv
	$(PY) -m mjxreward.bench all

clean:
	rm -rf $(VENV) $(MPLIB_VENV) .jax_cache
