# deepra: every target creates .venv on first use; nothing needs installing by hand.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export MPLBACKEND := Agg

.PHONY: install test demo bench solve-grid lint format clean refine rollouts train-value train-agent evaluate-agent reproduce

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first, pinned: a bare `torch` would pull a multi-GB CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[test]'
	# Headless MuJoCo rendering (EGL via Mesa); best effort: render tests skip without it.
	dpkg -s libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri) || echo "warning: no EGL; rendering tests will skip"
	touch $(STAMP)

install: $(STAMP)

# Two workers, one core each (tests/conftest.py gives each torch one thread): 8 min on this
# 2-core machine against 11 in one process.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder tests

# Solve (or load) the coarse cartpole value, filtered vs unfiltered episodes, table, GIF.
demo: $(STAMP)
	$(BIN)/python experiments/demo.py $(ARGS)

solve-grid: $(STAMP)
	$(BIN)/python experiments/solve_grid.py $(ARGS)

refine: $(STAMP)
	$(BIN)/python experiments/refinement_study.py $(ARGS)

rollouts: $(STAMP)
	$(BIN)/python experiments/filter_rollouts.py $(ARGS)

train-value: $(STAMP)
	$(BIN)/python experiments/train_value.py $(ARGS)

train-agent: $(STAMP)
	$(BIN)/python experiments/train_agent.py $(ARGS)

evaluate-agent: $(STAMP)
	$(BIN)/python experiments/evaluate_agent.py $(ARGS)

# The paper's four methods and the learned-value arm x 3 seeds at the issue's CPU size as two
# Hydra multiruns into one sweep dir (joblib locally; hydra/launcher=slurm on a cluster):
# conf/experiment/reproduce_cpu.yaml (SAC; the authors' setup), reproduce_cpu_cbf.yaml
# (SAC-CBF) and reproduce_cpu_racbf.yaml (the RACBF arms on the resolved grid, and the
# learned-value arm with the same filter).
# ~2.5 h on 2 cores, plus a one-time ~20 min solve of each grid value. Then Table 1 and
# Figs. 3-4 from the CSVs.
reproduce: $(STAMP)
	$(BIN)/python experiments/train_agent.py --multirun +experiment=reproduce_cpu $(ARGS)
	$(BIN)/python experiments/train_agent.py --multirun +experiment=reproduce_cpu_cbf $(ARGS)
	$(BIN)/python experiments/train_agent.py --multirun +experiment=reproduce_cpu_racbf $(ARGS)
	$(BIN)/python experiments/aggregate.py multirun/reproduce

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[bench]'
	$(BIN)/python benchmarks/grid_solver.py $(ARGS)
	$(BIN)/python benchmarks/env_speed.py
	$(BIN)/python benchmarks/filter_latency.py
	$(BIN)/python benchmarks/sac_speed.py
	$(BIN)/python benchmarks/splice_memory.py
	$(BIN)/python benchmarks/neural_di.py
	$(BIN)/python benchmarks/neural_throughput.py

lint: $(STAMP)
	$(BIN)/ruff check deepra tests experiments benchmarks
	$(BIN)/ruff format --check deepra tests experiments benchmarks

format: $(STAMP)
	$(BIN)/ruff format deepra tests experiments benchmarks
	$(BIN)/ruff check --fix deepra tests experiments benchmarks

clean:
	rm -rf $(VENV) outputs multirun .cache
