# toolreach: `make demo` sets everything up and runs the main job; `make test` runs the tests.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test install lint bench docs clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# torch first and pinned: the CPU build on this machine's disk; a bare `torch` pulls several GB
	$(PY) -m pip install --quiet "torch==2.13.0"
	$(PY) -m pip install --quiet -e ".[rl,dev,docs,ray]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	SDL_VIDEODRIVER=dummy $(VENV)/bin/toolreach demo

test: $(STAMP)
	SDL_VIDEODRIVER=dummy $(PY) -m pytest -q -n 2 --dist loadgroup --durations=10

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

bench: $(STAMP)
	SDL_VIDEODRIVER=dummy $(PY) scripts/bench_env.py

clean:
	rm -rf $(VENV) runs .pytest_cache
