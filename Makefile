# fvp: set-up, tests and the demo. `make demo` runs the main job, `make test` the test suite; both install
# what they need first (`make setup`).
CARGO ?= cargo
SUDO := $(shell [ "$$(id -u)" = 0 ] || command -v sudo >/dev/null 2>&1 && [ "$$(id -u)" != 0 ] && echo sudo)

.PHONY: setup test demo lint bench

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

test: setup
	$(CARGO) test --release

lint:
	$(CARGO) fmt --check
	$(CARGO) clippy --all-targets -- -D warnings

demo: setup
	$(CARGO) run --release -- relax cases/still_water_x2.toml --force

bench: setup
	$(CARGO) run --release --example bench_relax -- cases/still_water_x4.toml 300 50
