# carparam: `make run` derives the reference car's parameters; `make check` runs lint and the fast
# tests (minutes), `make test` every test.
# Both set everything up on a fresh machine (Python 3.11 + gcc): virtualenv, install, FMUs.

PYTHON_BOOT ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV        := .venv
PY          := $(VENV)/bin/python
STAMP       := $(VENV)/.carparam-installed
CAR         ?= data/cars/f3-ref
OUT         ?= out
PREFECT_PORT ?= 4200
TEST_WORKERS ?= 2

export PREFECT_HOME := $(CURDIR)/.prefect
export PREFECT_SERVER_ANALYTICS_ENABLED := false
export PYTHONUNBUFFERED := 1

.PHONY: all setup fmus run server stop-server check test lint bench serve deploy watch watch-run clean

all: run

$(STAMP): pyproject.toml
	@command -v $(PYTHON_BOOT) >/dev/null 2>&1 || { echo "need $(PYTHON_BOOT) (set PYTHON_BOOT=...)"; exit 1; }
	@test -x $(PY) || $(PYTHON_BOOT) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check --upgrade pip
	$(PY) -m pip install -q --disable-pip-version-check -e ".[test]"
	@touch $(STAMP)

setup: $(STAMP)

# rebuilds only FMUs whose sources or XML-derived start values changed
REFERENCE_CARS := data/cars/f3-ref data/cars/f3-ref-hybrid data/cars/gt-ref

fmus: $(STAMP)
	$(PY) -m refcar.build $(foreach c,$(sort $(CAR) $(REFERENCE_CARS)),--car $(c))

server: $(STAMP)
	$(PY) -m deployments.server ensure --port $(PREFECT_PORT)

stop-server: $(STAMP)
	$(PY) -m deployments.server stop --port $(PREFECT_PORT)

run: fmus server
	PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api $(PY) -m flows.full_car --car $(CAR) --out $(OUT)
	@echo "Prefect UI: http://127.0.0.1:$(PREFECT_PORT)"

# serves full-car (on demand), nightly (cron, one schedule per car of deployments/serve.toml: default every
# car under data/cars/) and on-change (watcher event) from one process, and the output root over HTTP on
# 127.0.0.1:$(FILES_PORT) (UI links point there; docs/operations.md); Ctrl-C stops it
FILES_PORT ?= 4280
serve: fmus server
	PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api $(PY) -m deployments.serve --out $(OUT) --files-port $(FILES_PORT)

# emits carparam.car.changed when the content of any file a run of a car of deployments/serve.toml hashes
# changes, wherever it lives (run beside `make serve`)
# the worker set-up's deployments (refused while make serve's are on the server)
deploy: fmus server
	PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api $(PY) -m deployments.setup_kind worker
	PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api $(VENV)/bin/prefect --no-prompt deploy --prefect-file deployments/prefect.yaml --all
	PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api $(PY) -m deployments.recovery

watch: fmus server
	PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api $(PY) -m deployments.watch

# the warm path of one person's edit loop: the watcher runs the flow itself, in its warm process
# (instead of an event for the on-change deployment; docs/operations.md)
watch-run: fmus server
	PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api $(PY) -m deployments.watch --run --out out

# ruff (lint + format check) and mypy, configured in pyproject.toml; run by `make test` and so by CI
lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m mypy

# pytest keeps the test modules it rewrote (and Python the modules it compiled) as bytecode under
# __pycache__/: with PYTHONDONTWRITEBYTECODE set, every collection and every subprocess a test starts
# compiles them again (collection about twice as long)
TEST_ENV := env -u PYTHONDONTWRITEBYTECODE CARPARAM_FMUS_BUILT=1

# each test file runs on one worker (--dist loadfile), so a module fixture (a server, a work pool,
# FMUs built for the module, a trained network) runs once, not once per worker; the files go to the
# workers in collection order (--no-loadscope-reorder; xdist would otherwise sort them by test count,
# the one-test flow files last), which tests/conftest.py makes slowest first (tests/durations.json)
XDIST := -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

# the loop while editing: lint and the fast tests (no Prefect server, no flow run), on every core
check: lint fmus
	$(TEST_ENV) $(PY) -m pytest -q -m "not slow" $(XDIST) -p no:cacheprovider

# everything, CI's target: the flow tests too, each worker with its own temporary Prefect server; the
# 25 slowest tests' times are printed
test: lint fmus
	$(TEST_ENV) $(PY) -m pytest -q -rs $(XDIST) --durations=25

bench: fmus server
	PREFECT_API_URL=http://127.0.0.1:$(PREFECT_PORT)/api $(PY) bench/run_all.py

clean:
	rm -rf $(OUT) build .pytest_cache data/cars/*/fmus
