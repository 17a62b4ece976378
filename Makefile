# smores: `make demo` and `make test` work on a fresh clone with Python 3.11+ and the package index.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
EXAMPLES := $(patsubst examples/%/topology.yaml,%,$(wildcard examples/*/topology.yaml))
# The examples with a working pose that deploys (overloaded-arm's is refused, by design).
DEPLOYABLE := mobile-manipulator-working walker-standing holonomic-vehicle-working rc-car-working

.PHONY: install test demo examples bench experiments scaling clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "smores needs Python 3.11+, found " + sys.version.split()[0] + " (set PYTHON=python3.11)")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,sim,cluster]'
	@touch $@

# The layer contract (pyproject.toml), the linter, then the suite in $(JOBS) worker processes (pytest-xdist).
test: install
	$(BIN)/lint-imports
	$(BIN)/ruff check .
	$(BIN)/pytest -n $(JOBS)

DEMO := out/mobile-manipulator

demo: install
	@mkdir -p $(DEMO)
	$(BIN)/smores plan examples/mobile-manipulator/topology.yaml examples/mobile-manipulator/poses.yaml -o $(DEMO)/plan.json
	@$(BIN)/smores summary $(DEMO)/plan.json
	$(BIN)/smores simulate $(DEMO)/plan.json --log $(DEMO)/run.mcap --pose-noise 0.001 --heading-noise 0.005 -o $(DEMO)/report.json
	@for k in paths alignment timeline; do $(BIN)/smores plot $(DEMO)/run.mcap --kind $$k -o $(DEMO)/$$k.png || exit 1; done
	@$(BIN)/python -c 'import json, sys; r = json.load(open(sys.argv[1])); print("simulated: success", r["success"], "makespan", r["makespan"], "s, real-time factor", r["realtime_factor"])' $(DEMO)/report.json
	@echo "plan, report, run log (Foxglove-readable MCAP) and plots in $(DEMO)/"

examples: install
	@for e in $(EXAMPLES); do \
	  mkdir -p out/$$e && \
	  $(BIN)/smores plan examples/$$e/topology.yaml examples/$$e/poses.yaml -o out/$$e/plan.json && \
	  echo "out/$$e/plan.json" || exit 1; \
	done
	@for e in $(DEPLOYABLE); do \
	  $(BIN)/smores deploy out/$$e/plan.json -o out/$$e/deploy.json && \
	  echo "out/$$e/deploy.json" || exit 1; \
	done

# Every benchmark, then each figure against the one recorded in docs/performance.md (ratios printed).
bench: install
	$(BIN)/python bench/run.py

JOBS ?= 2

# Sec. 6: the three tasks from their tables and two random initial settings each, simulated, paper vs
# pipelined schedule (18 runs).  Resumable: run it again to finish an interrupted batch.
experiments: install
	$(BIN)/smores batch experiments/paper.yaml -j $(JOBS) -o results/paper
	$(BIN)/smores plot results/paper/results.csv --kind makespan -o results/paper/makespan.png
	@cat results/paper/summary.md
	@echo "runs, results.csv, summary.md and makespan.png in results/paper/"

# Planning time of routed (and unrouted) random trees of 10 ... 5000 modules.
scaling: install
	$(BIN)/smores batch experiments/scaling.yaml -j $(JOBS) -o results/scaling
	$(BIN)/smores plot results/scaling/results.csv --kind scaling -o results/scaling/scaling.png
	@cat results/scaling/summary.md
	@echo "runs, results.csv, summary.md and scaling.png in results/scaling/"

clean:
	rm -rf out .pytest_cache .hypothesis
