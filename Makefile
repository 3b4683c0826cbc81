# hrp2_suspension developer workflow. Everything runs from the local .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo demo-walk test long-test lint docs bench sweep envelope faults clean distclean

install: $(STAMP)

$(BIN)/python:
	$(PY) -m venv $(VENV)

# the package as a PEP 660 editable install (its console scripts in .venv/bin): with setuptools
# and wheel both present pip would take the legacy 'setup.py develop', which puts them in
# .venv/lib/hrp2_suspension only (setup.cfg's script_dir, for ros2 run)
$(STAMP): requirements.txt setup.py | $(BIN)/python
	$(BIN)/pip install -r requirements.txt
	$(BIN)/pip install --no-deps --no-build-isolation --use-pep517 -e .
	touch $@

# the paper's Fig 8 experiment: an unexpected 1 cm object under a landing foot at 1.35 km/h,
# on the ROS 2 node graph in lockstep mode, its five nodes in one process by default (drop
# --graph for the one-process loop)
demo: install
	mkdir -p out
	MUJOCO_GL=egl $(BIN)/hrp2-suspension run obstacle --graph --speed-kmh 1.35 --duration 8 \
		--json out/demo.json --plot out/demo.png --frames out/demo_frames.png --bag out/demo.mcap

demo-walk: install
	mkdir -p out
	$(BIN)/hrp2-suspension run walk --speed-kmh 1.35 --duration 20 \
		--json out/walk.json --plot out/walk.png

test: install lint
	$(BIN)/python -m pytest -q test

# the nodes' containers over 10^5 ticks (test_long_runs.py; about 10 minutes): nothing grows
long-test: install
	HRP2_LONG_TICKS=100000 $(BIN)/python -m pytest -q test/test_long_runs.py -k no_node

lint: install
	$(BIN)/ruff check hrp2_suspension test bench

# docs/parameters.md and the comments of config/*.yaml, from hrp2_suspension/params/table.py
# (the YAML values stay; test/test_parameter_docs.py fails when they are stale)
docs: install
	$(BIN)/hrp2-suspension docs

bench: install
	$(BIN)/python bench/bench_loop.py
	$(BIN)/python bench/bench_loop.py --robot jvrc1
	$(BIN)/python bench/bench_robots.py

# long sweeps (about 5 minutes on 2 cores): docs/results.md's table
sweep: install
	$(BIN)/python bench/sweep_suspension.py --json out/sweep.json

envelope: install  # the stop envelope of docs/beyond-the-paper.md (512 + 128 cells: 12-30 minutes on 2 cores, resumable)
	$(BIN)/hrp2-suspension envelope --speeds 1.0:4.0:0.2 --disturbances operator,obstacle:0.01 \
	    --json out/envelope.json --plot out/envelope.png
	$(BIN)/hrp2-suspension envelope --speeds 1.35 --disturbances \
	    push:10@0,push:20@0,push:30@0,push:40@0,push:10@90,push:20@90,push:30@90,push:40@90 \
	    --json out/envelope_push.json --plot out/envelope_push.png

# every injected fault at 1.35 and 2.8 km/h on the node graph (4-7 minutes): the fault matrix
# of docs/faults.md; exits 1 when a row fails
faults: install
	mkdir -p out
	MUJOCO_GL=egl $(BIN)/hrp2-suspension faults --json out/faults.json --plot out/faults.png \
		> out/faults.md

clean:
	rm -rf out build install log .pytest_cache .ruff_cache .hypothesis *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -print -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
