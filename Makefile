# crackle: `make demo` and `make test` are the whole set-up on a fresh machine.
VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.deps-stamp
export VIRTUAL_ENV := $(abspath $(VENV))
export PATH := $(abspath $(VENV))/bin:$(HOME)/.cargo/bin:$(PATH)

.PHONY: build demo test test-rust test-py bench fmt clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "maturin>=1.5,<2"
	touch $(STAMP)

# Builds the Rust extension in release mode and installs the package (and its
# dependencies from pyproject.toml) into .venv.
build: $(STAMP)
	cd $(CURDIR) && maturin develop --release --extras test -q

demo: build
	crackle demo

test-rust:
	cargo test --release -p crackle-core

test-py: build
	$(PY) -m pytest -q

test: build test-rust test-py

bench: build
	crackle bench

fmt:
	cargo fmt --all

clean:
	rm -rf target $(VENV) crackle-out
