# hrp2_suspension developer workflow. Everything runs from the local .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint bench clean distclean

install: $(STAMP)

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): requirements.txt setup.py | $(BIN)/python
	$(BIN)/pip install -r requirements.txt
	$(BIN)/pip install -e . --no-deps
	touch $@

demo: install
	mkdir -p out
	$(BIN)/hrp2-suspension run walk --speed-kmh 1.35 --duration 20 \
		--json out/demo.json --plot out/demo.png

test: install
	$(BIN)/python -m pytest -q test

lint:
	$(BIN)/ruff check hrp2_suspension test bench

bench:
	$(BIN)/python bench/bench_loop.py

clean:
	rm -rf out build install log .pytest_cache .ruff_cache .hypothesis *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -print -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
