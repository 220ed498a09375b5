# Set-up, demo and tests. Every target creates/uses the local virtual environment .venv.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup demo test check test-all golden mutants lint format bench clean reproduce docs docs-figures sweep-figures

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,dask,plot,movie,cf,zarr,cuda,docs,units]"
	touch $(STAMP)

# optional, the system part of the set-up: the UDUNITS-2 C library (Debian's libudunits2-0) that the
# cfchecker and UDUNITS tests of tests/test_cf.py load, installed as .ci/run installs it (as root, with
# apt-get). Elsewhere it installs nothing: it prints the command to run and fails. make test does not
# need it (without the library those tests are skipped, with the reason).
.PHONY: setup-system
setup-system:
	@if $(PYTHON) -c 'import ctypes.util, sys; sys.exit(ctypes.util.find_library("udunits2") is None)'; then \
		echo "the UDUNITS-2 C library is installed: tests/test_cf.py runs in full"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get update -qq && apt-get install -y -qq libudunits2-0; \
	else \
		echo "the UDUNITS-2 C library is missing; install it as root, e.g. sudo apt-get install libudunits2-0 (Debian, Ubuntu); see README.md" >&2; \
		exit 1; \
	fi

demo: $(STAMP)
	mkdir -p out
	$(VENV)/bin/membrane-nb run demo -o out/demo.nc --force

# mypy: the files and settings of [tool.mypy] in pyproject.toml (about 15 s from a cold cache, under 1 s warm)
test: $(STAMP)
	$(VENV)/bin/ruff check membrane_nb tests benchmarks docs/examples
	$(VENV)/bin/mypy
	$(PY) -m pytest -q -m "not validate" --durations=20

# the fast tier for the edit loop: ruff, mypy and the tests marked fast (tests/conftest.py FAST_MODULES:
# the physics, the inputs, the golden datasets, the file conventions), stopping at the first failure;
# about a minute on 2 cores. make test (CI) runs everything.
check: $(STAMP)
	$(VENV)/bin/ruff check membrane_nb tests benchmarks docs/examples
	$(VENV)/bin/mypy
	$(PY) -m pytest -q -x -m "fast and not validate" --durations=10

# everything, with the tests marked validate: paper-scale checks, two more kill variants (about 2 minutes more)
test-all: $(STAMP)
	$(PY) -m pytest -q -m "validate or not validate"

# rewrite tests/data/golden: only for a change meant to change results (say so in CHANGELOG.md)
golden: $(STAMP)
	$(PY) -m tests.golden --write

# plant every bug of tests/mutants/bugs.py in a scratch copy and run the suite against each
mutants: $(STAMP)
	$(PY) -m tests.mutants

lint: $(STAMP)
	$(VENV)/bin/ruff check membrane_nb tests benchmarks docs/examples
	$(VENV)/bin/ruff format --check membrane_nb tests benchmarks
	$(VENV)/bin/mypy

format: $(STAMP)
	$(VENV)/bin/ruff format membrane_nb tests benchmarks
	$(VENV)/bin/ruff check --fix membrane_nb tests benchmarks

bench: $(STAMP)
	$(PY) benchmarks/throughput.py

# the panels that docs/reproduction.md shows: make reproduce's, copied into docs/figures
docs-figures: reproduce
	mkdir -p docs/figures
	cp out/figures/*.png docs/figures/

# the sweep figures that docs/tutorial.md shows: sweeps/tiny.yaml and sweeps/traction-disorder.yaml run into
# out/sweeps, every figure drawn into out/sweep-figures, the ones the tutorial shows copied into docs/figures/sweeps
# (about 1.5 minutes on 2 cores)
SWEEP_FIGURES := tiny_xi5_traction_std_x_t50 tiny_xi5_Phi_exponent traction-disorder_traction_std_x_t300 \
	traction-disorder_traction_excess_kurtosis_x_t300 traction-disorder_row_velocity_row0_t300
sweep-figures: $(STAMP)
	mkdir -p out/sweeps docs/figures/sweeps
	$(VENV)/bin/membrane-nb sweep sweeps/tiny.yaml -o out/sweeps/tiny --no-progress
	$(VENV)/bin/membrane-nb sweep sweeps/traction-disorder.yaml -o out/sweeps/traction-disorder --no-progress
	rm -rf out/sweep-figures
	$(VENV)/bin/membrane-nb figures out/sweeps/tiny/sweep.nc -o out/sweep-figures --select xi=5
	$(VENV)/bin/membrane-nb figures out/sweeps/traction-disorder/sweep.nc -o out/sweep-figures
	for f in $(SWEEP_FIGURES); do cp out/sweep-figures/$$f.png docs/figures/sweeps/ || exit 1; done

# the documentation site: docs/_build/html/index.html (warnings are errors; tests/test_site.py builds it too)
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html

clean:
	rm -rf out .pytest_cache .mypy_cache docs/_build
	find . -name __pycache__ -prune -exec rm -rf {} +

# Runs every figure scene and draws every panel into out/figures (about 3 minutes on 2 cores).
FIGURE_SCENES := fig2-ldm fig2-pm fig3-homogeneous fig3-heterogeneous fig4-eps015 fig4-eps045 fig5-swirls
reproduce: $(STAMP)
	mkdir -p out/figures
	for s in $(FIGURE_SCENES); do $(VENV)/bin/membrane-nb run $$s -o out/$$s.nc --force || exit 1; done
	for s in $(FIGURE_SCENES); do $(VENV)/bin/membrane-nb figures out/$$s.nc -o out/figures || exit 1; done
	$(PY) docs/examples/reproduction_numbers.py out | tee out/reproduction_numbers.txt
