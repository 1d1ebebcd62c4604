# Two promises: `make run` and `make test` work on a fresh clone.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench lint soak figures clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/railstep up

figures: $(STAMP)
	$(BIN)/railstep figures --out out

# The pure tests on every core (pytest-xdist); then the rest on two workers, the modules that
# start stacks one at a time on one of them (tests/conftest.py EXCLUSIVE_MODULES). Both runs
# go on if the first fails, and either failing fails the target.
test: $(STAMP)
	@status=0; \
	$(BIN)/python -m pytest -q -m 'pure and not slow' -n auto || status=1; \
	$(BIN)/python -m pytest -q -m 'not pure and not slow' -n 2 --dist loadgroup || status=1; \
	exit $$status

bench: $(STAMP)
	$(BIN)/python -m bench

soak: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) out build *.egg-info
