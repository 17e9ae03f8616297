# Two set-up commands (see README): `make demo` runs the main job on the MuJoCo sim,
# `make test` runs the test suite. Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	# uv resolves to the versions pip would and installs them in a fifth of pip's time (it
	# fetches and unpacks in parallel); pip stays in the venv (the plugin tests use it).
	# setuptools announces every editable install of a package-dir layout ("Editable
	# installation ... folders with the same name"): informational, so it is not shown
	$(BIN)/python -m pip install --quiet uv
	PYTHONWARNINGS="ignore:Editable installation" $(BIN)/uv pip install --quiet --python $(BIN)/python -e '.[dev]'
	touch $(STAMP)

# PYTHONDONTWRITEBYTECODE= (empty): where the host exports it, every daemon and CLI process of a run
# would compile all it imports again (uv installs no .pyc); the first import writes the cache
demo: $(STAMP)
	PYTHONDONTWRITEBYTECODE= MUJOCO_GL=egl $(BIN)/seagrip demo

test: $(STAMP)
	# three workers on two cores (much of a test is waiting on a real-time daemon); a module's
	# tests stay on one worker (tests/conftest.py), so its daemons start once
	PYTHONDONTWRITEBYTECODE= MUJOCO_GL=egl $(BIN)/python -m pytest -q -n 3 --dist loadgroup
	$(BIN)/ruff check .

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
