# The two commands of the README: `make demo` and `make test`. Both set up .venv from scratch,
# from the lock (uv.lock): the same versions of every runtime, test and lint package on every
# machine. `make lock` bumps it (README: "Dependencies and the lock").
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
UV     := $(BIN)/uv
STAMP  := $(VENV)/.installed
LATEST ?= .venv-latest

# uv: use this machine's Python, never download one; the venv is .venv.
export UV_PYTHON_DOWNLOADS := never
export UV_PROJECT_ENVIRONMENT := $(abspath $(VENV))

EXPORT := UV=$(UV) bash requirements/export.sh

.PHONY: demo test test-all test-latest lint lock check-lock bench clean

# The bootstrap: a venv holding the hash-pinned uv (requirements/uv.txt); uv then syncs the
# lock's exact set into it, uv included (pyproject's dev group), and removes anything else.
$(UV): requirements/uv.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check --require-hashes --no-deps \
		-r requirements/uv.txt

$(STAMP): pyproject.toml uv.lock | $(UV)
	$(UV) sync --quiet --locked --all-extras
	touch $(STAMP)

demo: $(STAMP)
	mkdir -p out
	$(BIN)/swarmplan sim mission_configs/paper-4uav.yaml --speedup 10 --report out/report.json --track out/track.csv --png out/sim.png

lint: $(STAMP) check-lock
	$(BIN)/ruff check agent planners sitl tests bench deploy
	$(BIN)/mypy

# The README's test command: lint, types, and every test but the long whole-swarm flights
# marked `flight` beyond the first of each kind (pyproject: markers). CI runs those too.
test: $(STAMP) lint
	$(BIN)/pytest -q

# What CI runs on top: the suite with every flight.
test-all: $(STAMP) lint
	SWARMPLAN_ALL_FLIGHTS=1 $(BIN)/pytest -q

# The canary: the newest releases inside pyproject's ranges, no lock, in a venv of their own.
# Only the lock is supported; this says early when a new release breaks the project.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/pip install --quiet --disable-pip-version-check --require-hashes --no-deps \
		-r requirements/uv.txt
	VIRTUAL_ENV=$(abspath $(LATEST)) $(LATEST)/bin/uv pip install --quiet --upgrade \
		--python $(LATEST)/bin/python -e ".[test,plot]"
	$(LATEST)/bin/pip list --format=freeze --disable-pip-version-check > $(LATEST)/versions.txt
	$(LATEST)/bin/ruff check agent planners sitl tests bench deploy
	$(LATEST)/bin/mypy
	$(LATEST)/bin/pytest -q -m "not slow and not extended"

# Bump every locked version to the newest release inside pyproject's ranges (or one package:
# make lock UPGRADE="--upgrade-package NAME").
UPGRADE ?= --upgrade
lock: $(STAMP)
	$(UV) lock $(UPGRADE)
	$(EXPORT) > requirements/constraints.txt

# The lock must match pyproject.toml (uv refuses to sync a stale one; this says so in lint),
# and the constraints exported from it must match the lock.
check-lock: $(STAMP)
	$(UV) lock --check --quiet
	@$(EXPORT) | diff -u requirements/constraints.txt - \
		|| { echo "requirements/constraints.txt is stale: run make lock"; exit 1; }

bench: $(STAMP)
	$(BIN)/python -m bench.planners
	$(BIN)/python -m bench.allocation

clean:
	rm -rf $(VENV) $(LATEST) out .pytest_cache .mypy_cache .ruff_cache
