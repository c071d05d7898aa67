# toolreach: `make demo` installs the package alone (no torch, Ray or docs tools) and runs the
# demo; `make install` installs every extra; `make test` runs the tests (every extra installed).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# Two stamps: CORE = the package and its own dependencies, FULL = every extra as well. FULL's
# recipe touches CORE too, so a venv with every extra never reinstalls for the demo; each is
# redone when pyproject.toml is newer than it.
CORE := $(VENV)/.installed-core
FULL := $(VENV)/.installed

.PHONY: demo test install lint bench docs clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(CORE): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e .
	touch $(CORE)

# torch first and pinned to the tested CPU build: a bare `torch` pulls several GB of CUDA libraries
$(FULL): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet "torch==2.13.0"
	$(PY) -m pip install --quiet -e ".[rl,dev,docs,ray,data,sbx]"
	touch $(FULL) $(CORE)

install: $(FULL)

demo: $(CORE)
	SDL_VIDEODRIVER=dummy $(VENV)/bin/toolreach demo

test: $(FULL)
	SDL_VIDEODRIVER=dummy $(PY) -m pytest -q -n 2 --dist loadgroup --durations=10

lint: $(FULL)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

docs: $(FULL)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

bench: $(CORE)
	SDL_VIDEODRIVER=dummy $(PY) scripts/bench_env.py

clean:
	rm -rf $(VENV) runs .pytest_cache
