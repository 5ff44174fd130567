# The two set-up commands of the README: `make demo` and `make test`.
# Both work on a fresh machine: they create the virtualenv and build what they need.

VENV     ?= .venv
PYTHON   ?= python3
BIN      := $(VENV)/bin
STAMP    := $(VENV)/.installed
# Peers are installed for the tests so that the benchmark comparison runs in CI.
PACKAGES := maturin numpy scipy matplotlib h5py pytest vqf imufusion ahrs

.PHONY: demo test test-rust test-python build bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet $(PACKAGES)
	touch $@

build: $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) $(BIN)/maturin develop --release --quiet

demo: build
	$(BIN)/otolith demo

test: test-rust test-python

test-rust:
	cargo test --workspace --exclude otolith-py

test-python: build
	$(BIN)/python -m pytest -q python/tests

bench:
	cargo bench -p otolith --bench update

clean:
	rm -rf $(VENV) target out
