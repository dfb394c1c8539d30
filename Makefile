# Self-contained set-up: everything goes into a project-local virtualenv (.venv),
# never the system Python. `make bench` runs the main job, `make test` the tests.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
export SDL_VIDEODRIVER ?= dummy
export MPLBACKEND ?= Agg

.PHONY: install bench test lint perf peer-venv clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q "torch==2.13.0"
	$(BIN)/pip install -q -e ".[train,dev,video]"
	touch $(STAMP)

bench: $(STAMP)  ## the time-to-goal benchmark on its default config
	$(BIN)/kiwi benchmark

test: $(STAMP)  ## lint, then the whole test suite
	$(BIN)/ruff check .
	$(BIN)/pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis out
