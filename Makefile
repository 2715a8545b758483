# Two commands on a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
STAMP_DEV := $(VENV)/.installed-dev
OUT ?= out

.PHONY: demo test install install-dev lint bench clean model browser

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[stats,ui]"
	touch $@

$(STAMP_DEV): $(STAMP) pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $@

install: $(STAMP)

install-dev: $(STAMP_DEV)

# `usarteam compile` compiles the numba kernels in processes side by side (a fresh checkout's
# first run would compile them one after the other); with a warm cache it only loads them.
demo: $(STAMP)
	$(BIN)/usarteam compile
	$(BIN)/usarteam demo --out $(OUT)/demo

# The console's end-to-end tests drive Debian's chromium (Playwright's own browser download
# does not work here): installed with apt-get when missing (CI runs as root).
browser:
	@test -x /usr/bin/chromium || { apt-get update && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium; }

# The kernels first (see demo), so that the suite's two workers do not both compile them.
test: $(STAMP_DEV) browser
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/usarteam compile
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

lint: $(STAMP_DEV)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/world.py
	$(BIN)/python benchmarks/perception.py

# The shipped MAXQ models (src/usarteam/data/), made by the training command: the shielded
# configuration (every shield on) and the paper configuration (no shield). The shielded seed is
# the one selected on the tuning layouts (benchmarks/model_selection.py, docs/control.md).
model: $(STAMP)
	$(BIN)/python -m usarteam.control.training --config shielded --robots 10 --trials 30 --seed 2 \
		--out src/usarteam/data/maxq_team.maxq.json \
		--csv $(OUT)/train/maxq_team.csv --png $(OUT)/train/maxq_team.png
	$(BIN)/python -m usarteam.control.training --config paper --robots 10 --trials 60 --seed 0 \
		--out src/usarteam/data/maxq_team_paper.maxq.json \
		--csv $(OUT)/train/maxq_team_paper.csv --png $(OUT)/train/maxq_team_paper.png

clean:
	rm -rf $(OUT) .pytest_cache
