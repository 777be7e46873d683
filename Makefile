# Every target runs inside .venv (created by `make install`).
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
RUNS   ?= runs
# `make train` picks the paper config on a GPU machine, the small cpu config otherwise.
BACKEND = $(shell $(PY) -c "import jax; print(jax.default_backend())" 2>/dev/null)
ON_GPU = $(filter gpu cuda,$(BACKEND))
TRAIN_CONFIG ?= $(if $(ON_GPU),paper,cpu)
# `make bench` measures the paper's sizes on a GPU and sizes a 2-core CPU compiles in minutes otherwise (the whole
# block set's world at 16 scenes compiles for more than 10 min there, the ResNet-50 nets for several).
BENCH_ENV_ARGS ?= $(if $(ON_GPU),--batch 16,--batch 4 --objects 4 --pool cube,plank,pillar,cylinder)
BENCH_NET_ARGS ?= $(if $(ON_GPU),--batch 2,--batch 1 --arch tiny --resolution 64 --dtype float32)

.PHONY: install test train sweep eval reproduce catch bench oracle clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml constraints/cpu-lock.txt
	python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	# The pinned CPU set: jax 0.6.2 keeps MJX fast on CPU (see README).
	$(PIP) install -q -c constraints/cpu-lock.txt -e ".[dev]"
	touch $@

# XLA compiles one program on one core, and compiling is most of the suite's time: two workers, each given whole
# files (their module fixtures compile once), cut it by about a quarter on 2 cores (README). 0: one process.
TEST_WORKERS ?= 2

test: install
	$(PY) -m pytest -q --durations=15 -n $(TEST_WORKERS) --dist loadfile tests

train: install
	$(PY) -m experiments.train --config $(TRAIN_CONFIG) --out $(RUNS)/train-$(TRAIN_CONFIG)

sweep: install
	$(PY) -m experiments.sweep --config smoke --out $(RUNS)/sweep --seeds 2 --lr 1e-4 3e-4

eval: install
	$(PY) -m experiments.evaluate --checkpoint $(RUNS)/train-$(TRAIN_CONFIG) \
	  --scenarios experiments/scenarios/hard --trials 20 --out $(RUNS)/eval-$(TRAIN_CONFIG)/hard.json

reproduce: install
	$(PY) -m experiments.reproduce --out $(RUNS)/reproduce

catch: install
	$(PY) -m experiments.catch train --config default --out $(RUNS)/catch

bench: install
	$(PY) -m experiments.bench --suite env $(BENCH_ENV_ARGS) --json $(RUNS)/bench/env.json
	$(PY) -m experiments.bench --suite networks $(BENCH_NET_ARGS) --json $(RUNS)/bench/networks.json
	$(PY) -m experiments.bench --suite catch --json $(RUNS)/bench/catch.json
	$(PY) -m experiments.bench --suite train --config $(TRAIN_CONFIG) --json $(RUNS)/bench/train.json

oracle: install
	$(PY) -m experiments.oracle --trials 20 --json $(RUNS)/oracle.json

clean:
	rm -rf $(RUNS) .pytest_cache
