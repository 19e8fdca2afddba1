# fvp: set-up, tests and the main job. `make pipeline` runs the default case end to end (relax, dam break,
# analysis, plots, report), `make test` the test suite; both install what they need first (`make setup`).
# `make reports` regenerates the reports kept under reports/.
CARGO ?= cargo
SUDO := $(shell [ "$$(id -u)" = 0 ] || command -v sudo >/dev/null 2>&1 && [ "$$(id -u)" != 0 ] && echo sudo)

.PHONY: setup paraview test demo pipeline reports lint bench skip-savings peers accuracy

DEFAULT_CASE := cases/lobovsky_h300_2d_coarse.toml

setup:
	@if ! pkg-config --exists hdf5 2>/dev/null; then \
	  if command -v apt-get >/dev/null 2>&1; then \
	    echo "installing the HDF5 development package (libhdf5-dev)"; \
	    $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq libhdf5-dev pkg-config; \
	  else \
	    echo "HDF5 not found: install the HDF5 C library and headers (e.g. 'dnf install hdf5-devel'," \
	         "'brew install hdf5'), or build with 'cargo build --features static-hdf5'"; exit 1; \
	  fi; \
	fi
	@python3 -c "import h5py" 2>/dev/null || python3 -m pip install --quiet h5py || \
	  echo "note: h5py could not be installed; the h5py interop test will be skipped"

# ParaView (pvpython) and xvfb for the ParaView interop test (tests/integration/paraview.rs), from the
# distribution (Debian 12: ParaView 5.11, about 230 MB to download); a note where apt-get or root is missing
# (the test then skips). Only `make test` needs it, so `make pipeline` does not install it.
paraview:
	@if ! command -v pvpython >/dev/null 2>&1 || ! command -v xvfb-run >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1 && { [ "$$(id -u)" = 0 ] || command -v sudo >/dev/null 2>&1; }; then \
	    echo "installing ParaView and xvfb for the ParaView interop test (python3-paraview xvfb xauth)"; \
	    $(SUDO) apt-get update -qq && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      --no-install-recommends python3-paraview xvfb xauth >/dev/null || \
	      echo "note: ParaView could not be installed; the ParaView interop test will be skipped"; \
	  else \
	    echo "note: pvpython or xvfb-run not found and no apt-get/root to install them; the ParaView interop" \
	         "test will be skipped"; \
	  fi; \
	fi

test: setup paraview
	$(CARGO) test --release

lint:
	$(CARGO) fmt --check
	$(CARGO) clippy --all-targets -- -D warnings

pipeline: setup
	$(CARGO) run --release -- pipeline $(DEFAULT_CASE)

demo: pipeline

# The reports kept in the repository, as the current code produces them (never edited by hand).
reports: setup
	$(CARGO) run --release -- pipeline $(DEFAULT_CASE) --publish reports/lobovsky_h300_2d_coarse
	$(CARGO) run --release -- pipeline cases/lobovsky_h300_2d.toml --publish reports/lobovsky_h300_2d

# Issue 21's targets (about four hours of two cores): reports/accuracy/targets.md from the runs in
# runs/accuracy_targets/ (a run whose result is there is not repeated; ACCURACY_ONLY picks groups or jobs).
ACCURACY_ONLY ?=
accuracy: setup
	$(CARGO) build --release
	python3 reports/accuracy/targets.py --jobs 2 $(if $(ACCURACY_ONLY),--only $(ACCURACY_ONLY))

# The run-time-against-error sweep (about half an hour): reports/bench/{bench.md,bench.csv,pareto.png}.
bench: setup
	$(CARGO) run --release -- bench cases/bench/sweep.toml -o reports/bench

# What each skip of unneeded work saves (reports/performance/README.md).
skip-savings: setup
	$(CARGO) run --release --example skip_savings -- 30 runs/dam_break_x2/run.h5 60

# fvp side by side with PySPH 1.0b2 (EDAC, WCSPH, IISPH) on the Lobovsky 2D case at D = 20 and 10 mm:
# reports/peers/README.md. PySPH goes into a virtual environment under runs/peers/venv (git-ignored).
# PEERS_THREADS sets the threads of every run (OpenMP with OMP_WAIT_POLICY=passive for PySPH);
# PEERS_DATA_DIR is passed to `fvp analyze --data-dir`; PEERS_ORDER is the fvp (A) / EDAC (B) order.
PEERS_THREADS ?= 1
PEERS_ORDER ?= ABBA
PEERS_DATA_DIR ?=
# PEERS_FVP: the fvp binary the runs use (default $CARGO_TARGET_DIR/release/fvp, else target/release/fvp).
PEERS_FVP ?=
PEERS_VENV := runs/peers/venv
peers: setup
	$(CARGO) build --release
	@test -x $(PEERS_VENV)/bin/python || python3 -m venv $(PEERS_VENV)
	@$(PEERS_VENV)/bin/python -c "import pysph, scipy; assert pysph.__version__ == '1.0b2'" 2>/dev/null || \
	  $(PEERS_VENV)/bin/pip install --quiet pysph==1.0b2 scipy
	python3 peers/run.py --threads $(PEERS_THREADS) --order $(PEERS_ORDER) \
	  $(if $(PEERS_DATA_DIR),--data-dir $(PEERS_DATA_DIR)) $(if $(PEERS_FVP),--fvp $(PEERS_FVP))
