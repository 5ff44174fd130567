# The two set-up commands of the README: `make demo` and `make test`.
# Both work on a fresh machine: they create the virtualenv and build what they need.

VENV     ?= .venv
PYTHON   ?= python3
BIN      := $(VENV)/bin
STAMP    := $(VENV)/.installed
# Peers are installed for the tests so that the benchmark comparison runs in CI.
PACKAGES := maturin numpy scipy matplotlib h5py pytest vqf imufusion ahrs

.PHONY: demo test test-rust test-python build bench clean fuzz soak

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
	cargo build -p otolith --no-default-features
	cargo build -p otolith-c

# The live page's browser test: Debian's chromium and playwright-core from npm (which drives
# it; no browser download). Installed only when missing; CI runs as root.
CHROMIUM        := /usr/bin/chromium
PLAYWRIGHT_CORE := $(VENV)/node/node_modules/playwright-core

$(CHROMIUM):
	apt-get update -qq
	DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium

$(PLAYWRIGHT_CORE): | $(STAMP)
	command -v npm >/dev/null || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nodejs npm)
	npm install --silent --no-audit --no-fund --prefix $(VENV)/node playwright-core@1.66.0

test-python: build $(CHROMIUM) $(PLAYWRIGHT_CORE)
	$(BIN)/python -m pytest -q python/tests

bench:
	cargo bench -p otolith --bench update --bench prediction

clean:
	rm -rf $(VENV) target out

# Fuzzing (not in `make test`): each target for FUZZ_SECONDS on the nightly toolchain, new
# inputs kept in fuzz/work (ignored), the repository's small corpus in fuzz/corpus.
FUZZ_SECONDS ?= 30
FUZZ_TARGETS := recording_line gyro_calibration_text tracker_update rift_report freepie_datagram text_line

fuzz:
	command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz
	cd fuzz && for target in $(FUZZ_TARGETS); do \
		mkdir -p work/$$target && \
		cargo +nightly fuzz run -O $$target work/$$target corpus/$$target -- \
			-max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 || exit 1; \
	done

# The 24-hour soak (86.4 M samples; not in `make test`).
soak: build
	mkdir -p out && $(BIN)/otolith bench soak --hours 24 --json out/soak.json --force
