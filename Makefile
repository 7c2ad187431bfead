# Two commands: `make run` (the quick-start Taylor-Green job) and `make test`.
# Each creates the virtual environment .venv on first use.
PYTHON ?= python3
VENV ?= .venv
STAMP := $(VENV)/.installed-stamp

.PHONY: run test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/sphles run examples/taylor_green_small.toml --force
	$(VENV)/bin/sphles analyze runs/taylor_green_small
	$(VENV)/bin/sphles plot runs/taylor_green_small --time 14 --slices R -o runs/taylor_green_small/figures/energy.png

test: $(STAMP)
	$(VENV)/bin/python -m pytest

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/bench_step.py

clean:
	rm -rf $(VENV) runs
