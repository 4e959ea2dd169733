# The README's commands. A venv in .venv with the pinned installs, made on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell cksum pyproject.toml | cut -d' ' -f1)

.PHONY: run test bench pictures setup clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[test,render,tune]"
	rm -f $(VENV)/.installed-*
	touch $(STAMP)

run: $(STAMP)            ## the main job
	$(BIN)/python -m maac_sb3.quickstart --env ForagingSemiClustered-v0 --folder demo-logs

test: $(STAMP)           ## the whole test suite, one pytest-xdist worker per core (tests/conftest.py shares the threads)
	$(BIN)/python -m pytest -q -n auto --dist worksteal

bench: $(STAMP)          ## throughput beside mpe2 and VMAS (installs the optional peers)
	$(BIN)/python -m pip install --quiet -e ".[bench]"
	$(BIN)/python benchmarks/throughput.py

pictures: $(STAMP)       ## the layout pictures of docs/environment.md
	$(BIN)/python benchmarks/layout_pictures.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
