# Each target sets up .venv itself on first use (python3 >= 3.10 is all it needs).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

.PHONY: demo test lint paper bench clean
demo: $(STAMP)
	$(BIN)/visservo serve

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

paper: $(STAMP)
	$(BIN)/visservo run --preset paper --duration 10 --out out/paper-10s
	$(BIN)/visservo run --preset paper --duration 100 --out out/paper-100s

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sim.py
	$(BIN)/python benchmarks/bench_batch.py
	$(BIN)/python benchmarks/bench_vision.py
	$(BIN)/python benchmarks/bench_app.py

clean:
	rm -rf $(VENV) out
