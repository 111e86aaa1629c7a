# wheelnav: `make demo` and `make test` each set up .venv from nothing, then run.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	# torch first, the CPU build that lies on this machine's disk (else pip pulls a CUDA build)
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e '.[dev,ray]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/wheelnav demo

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/pytest -n 2 -q -m "not realtime"
	$(BIN)/pytest -q -m realtime

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/wheelnav bench nmea

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
