# crackle: `make demo` and `make test` are the whole set-up on a fresh machine.
VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.deps-stamp
export VIRTUAL_ENV := $(abspath $(VENV))
export PATH := $(abspath $(VENV))/bin:$(HOME)/.cargo/bin:$(PATH)

.PHONY: build demo test test-rust test-py bench fmt clean blender blender-venv blender-test

# The Blender side (crackle.blender): bpy 5.0.1 needs Python 3.11 and numpy < 2, so its own venv.
BVENV   := .venv-blender
BPY     := $(BVENV)/bin/python
BSTAMP  := $(BVENV)/.deps-stamp

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "maturin>=1.5,<2"
	touch $(STAMP)

# Builds the Rust extension in release mode and installs the package (and its
# dependencies from pyproject.toml) into .venv.
build: $(STAMP)
	cd $(CURDIR) && maturin develop --release --extras test -q
	@# bytecode for the editable package: where PYTHONDONTWRITEBYTECODE is set, every process
	@# would otherwise compile crackle's modules again (~0.1 s of each run's start)
	$(PY) -m compileall -q python/crackle

demo: build
	crackle demo

test-rust:
	cargo test --release -p crackle-core

# the Blender tests skip (with the reason) in .venv; where .venv-blender exists they run there too
test-py: build
	$(PY) -m pytest -q
	@if [ -x $(BPY) ]; then $(MAKE) --no-print-directory blender-venv && $(BPY) -m pytest -q tests/test_blender.py; fi

test: build test-rust test-py

bench: build
	crackle bench

fmt:
	cargo fmt --all

$(BSTAMP): pyproject.toml
	python3.11 -m venv $(BVENV)
	$(BPY) -m pip install -q --upgrade pip
	$(BPY) -m pip install -q "maturin>=1.5,<2" "numpy<2" "bpy==5.0.1"
	touch $(BSTAMP)

# crackle (editable, with the [blender] extra: bpy 5.0.1, numpy < 2) in .venv-blender
blender-venv: $(BSTAMP)
	env VIRTUAL_ENV=$(abspath $(BVENV)) PATH=$(abspath $(BVENV))/bin:$(HOME)/.cargo/bin:$$PATH \
		maturin develop --release --extras test,blender -q

# dist/crackle-blender-<version>.zip: the extension for Blender's "Install from Disk"
blender: blender-venv
	$(BPY) packaging/blender/build.py --out dist --pip $(BVENV)/bin/pip --maturin $(abspath $(BVENV))/bin/maturin

blender-test: blender
	$(BPY) -m pytest -q tests/test_blender.py

clean:
	rm -rf target $(VENV) $(BVENV) crackle-out dist
