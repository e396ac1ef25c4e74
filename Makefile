# Two entry points (see README): `make demo` and `make test`. Both create .venv on first use.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
# pytest-xdist workers: the suite mostly waits on robots in real or scaled time (its CPU time is
# ~200 s of the ~500 s two cores offer over a 2-worker run), so three workers overlap the waits on
# a 2-core box (2 workers: ~4:15, 3: ~3:20 here with other load); tests are isolated (ports from
# free_port, files in tmp_path). Tests marked `serial` (load tests) run afterwards on their own.
# JOBS=0: everything in one process.
JOBS    ?= 3
STAMP   := $(VENV)/.installed

.PHONY: demo test lint typecheck pytest bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pioneer-bridge demo

test: $(STAMP) lint typecheck pytest

lint: $(STAMP)
	$(BIN)/ruff check --no-cache .
	$(BIN)/ruff format --no-cache --check .

typecheck: $(STAMP)
	$(BIN)/mypy

# bytecode caches on (__pycache__/ is ignored by git) even where the environment turns them off
# (PYTHONDONTWRITEBYTECODE, common in containers): otherwise every worker re-compiles and
# assert-rewrites every test module (collection 9 s -> 4 s) and every subprocess the project
PYTEST  := env -u PYTHONDONTWRITEBYTECODE $(BIN)/pytest

pytest: $(STAMP)
ifeq ($(JOBS),0)
	$(PYTEST) -q
else
	$(PYTEST) -q -n $(JOBS) --dist worksteal -m "not serial"
	$(PYTEST) -q -m serial
endif

bench: $(STAMP)
	$(BIN)/python -m bench.run_all

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
