# Two commands: `make run` (the quick-start Taylor-Green job) and `make test`.
# Each creates the virtual environment .venv on first use; `make run` installs only what the
# run needs (numpy, numba, h5py, matplotlib), `make test` adds the [test] extra (numba-cuda
# for the simulator and PTX tests, yt, mpi4py and MPICH, mkdocs: about 1.2 GB).  `make docs`
# builds the documentation site into site/ (mkdocs, strict: broken links are errors).
PYTHON ?= python3
VENV ?= .venv
BASE_STAMP := $(VENV)/.installed-base
TEST_STAMP := $(VENV)/.installed-test
DOCS_STAMP := $(VENV)/.installed-docs

.PHONY: run test bench docs clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip

$(BASE_STAMP): pyproject.toml | $(VENV)/bin/python
	$(VENV)/bin/pip install -q -e .
	touch $(BASE_STAMP)

$(TEST_STAMP): pyproject.toml | $(VENV)/bin/python
	$(VENV)/bin/pip install -q -e '.[test]'
	touch $(BASE_STAMP) $(TEST_STAMP)

$(DOCS_STAMP): pyproject.toml | $(VENV)/bin/python
	$(VENV)/bin/pip install -q -e '.[docs]'
	touch $(BASE_STAMP) $(DOCS_STAMP)

run: $(BASE_STAMP)
	$(VENV)/bin/sphles run examples/taylor_green_small.toml --force
	$(VENV)/bin/sphles analyze runs/taylor_green_small
	$(VENV)/bin/sphles plot runs/taylor_green_small --time 14 --slices R -o runs/taylor_green_small/figures/energy.png

# -n auto: one pytest worker per core (pytest-xdist); the CUDA-simulator tests run on one
# core each, so two workers halve their share of the suite on a 2-core machine.  worksteal:
# an idle worker takes queued tests from the other, so a long test near the end does not
# leave a core idle.
test: $(TEST_STAMP)
	$(VENV)/bin/python -m pytest -n auto --dist worksteal

bench: $(BASE_STAMP)
	$(VENV)/bin/python benchmarks/bench_step.py

# The site from docs/ (mkdocs.yml) into site/; strict: a broken link, a missing anchor or an
# API reference that does not resolve is an error (tests/test_docs.py builds it too).
docs: $(DOCS_STAMP)
	$(VENV)/bin/python -m mkdocs build --strict

clean:
	rm -rf $(VENV) runs site
