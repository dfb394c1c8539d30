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
	$(BIN)/pip install -q -e ".[all,dev,zoo,cluster]"
	touch $(STAMP)

bench: $(STAMP)  ## the time-to-goal benchmark on its default config (results identical for any --workers)
	$(BIN)/kiwi benchmark --workers 2

test: $(STAMP)  ## lint, types, the layer contract, then the whole test suite
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/lint-imports
	$(BIN)/pytest -q -n 2

perf: $(STAMP)  ## kiwi perf (make peer-venv first for the gym-pusht peer)
	$(BIN)/kiwi perf

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis out

# gym-pusht 0.1.8 pins pymunk < 7, so the peer lives in its own venv; `kiwi perf
# --peer-python .venv-peer/bin/python` runs PushT-v0 there in a subprocess.
PEER_VENV ?= .venv-peer
peer-venv:  ## a separate venv holding gym-pusht (the `kiwi perf` peer env)
	$(PYTHON) -m venv $(PEER_VENV)
	$(PEER_VENV)/bin/pip install -q "gym-pusht==0.1.8"
	$(PEER_VENV)/bin/python -c "import gymnasium, gym_pusht; gymnasium.make('gym_pusht/PushT-v0', obs_type='state')"
