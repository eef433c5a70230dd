# Quick start: `make demo` (the main job) and `make test` (the test suite).
# Each target sets itself up: it creates .venv if absent and installs the package with its extras.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-slow lint bench bench-smoke clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,bench,ray]'
	$(BIN)/python -c "import torch, sys; sys.exit(0 if '+cpu' in torch.__version__ or not torch.cuda.is_available() else 1)"
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/bt-manip demo --out out

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow || [ $$? -eq 5 ]

lint: $(STAMP)
	$(BIN)/ruff check bt_manip sim_world tests
	$(BIN)/mypy bt_manip sim_world

# Every benchmark in a short form (a few problems, a few scenes; a few minutes on 2 cores), so
# that they keep working. The full runs are documented in docs/benchmarks.md. MBM_PROBLEMS may
# name the MotionBenchMaker archive (default: the fixture problems in tests/fixtures/mbm).
BENCH_STAMP := $(VENV)/.installed-bench
SMOKE := out/bench-smoke
MBM_PROBLEMS ?= tests/fixtures/mbm/problems

$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench,ray]'
	touch $(BENCH_STAMP)

bench-smoke: $(BENCH_STAMP)
	mkdir -p $(SMOKE)
	$(BIN)/bt-manip bench planner --problems $(MBM_PROBLEMS) --limit 2 --timeout 0.5 --peer pybullet-planning --json $(SMOKE)/planner.json
	$(BIN)/bt-manip bench pick-place --scenes 2 --kind single --json $(SMOKE)/pick_place.json
	$(BIN)/bt-manip bench pick-place --scenes 1 --faults benchmarks/faults/perception_bias.yaml --reactive both --json $(SMOKE)/reactive_perception_bias.json
	$(BIN)/bt-manip bench tick --runs 2 --json $(SMOKE)/tick.json
	$(BIN)/bt-manip bench startup --repeats 1 --json $(SMOKE)/startup.json
	$(BIN)/bt-manip bench faults --episodes 30 --seed 0 --json $(SMOKE)/faults.json
	$(BIN)/bt-manip bench report --inputs $(SMOKE) --out $(SMOKE)/benchmarks.md
	$(BIN)/python benchmarks/bench_tick.py --ticks 100 --repeats 2
	$(BIN)/python benchmarks/bench_ik.py --targets 10 --repeats 1
	$(BIN)/python benchmarks/bench_collision.py --n 500
	$(BIN)/python benchmarks/bench_retime.py --paths 3
	$(BIN)/python benchmarks/bench_feasibility.py --candidates 10 --runs 1
	$(BIN)/python benchmarks/bench_grasp_planning.py --repeats 5
	$(BIN)/python benchmarks/bench_pick_place.py --runs 1

clean:
	rm -rf out build *.egg-info
