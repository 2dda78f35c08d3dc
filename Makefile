# Two set-up commands for a fresh machine: `make demo` (the main job on built-in data) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out/demo

.PHONY: demo test lint bench clean setup

setup: $(STAMP)

$(STAMP): pyproject.toml
	@infra/ensure_system_deps.sh
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[test]'
	@$(BIN)/python -c "from server.splat.cpu import warm_up; print(f'numba kernels compiled and cached: {warm_up():.0f} s')"
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/exploregs demo --out $(OUT)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -x -m "not slow" -n 3 --dist loadfile --durations=15

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf out build *.egg-info
