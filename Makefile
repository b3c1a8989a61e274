# relume: two commands on a fresh machine, `make demo` and `make test`.
# Each creates the environment (.venv, plus the apt packages the renderer needs) first.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Mitsuba's fast llvm_ad_rgb variant needs LLVM 19 (relume points DRJIT_LIBLLVM_PATH at it
# when present, and falls back to scalar_rgb without it).
LIBLLVM := /usr/lib/x86_64-linux-gnu/libLLVM-19.so
# The viewer's browser tests drive headless Chromium (Debian's package) through playwright.
CHROMIUM := /usr/bin/chromium
# Tests and the demo use both cores; keep BLAS from oversubscribing them.
export OMP_NUM_THREADS ?= 2

.PHONY: env demo test docs bench ground-truth clean

env: $(STAMP)

$(STAMP): pyproject.toml
	@if [ ! -e $(LIBLLVM) ] && command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  echo "installing libllvm19 (for Mitsuba's llvm variant)" >&2; \
	  apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null \
	  || echo "libllvm19 not installed: Mitsuba will use scalar_rgb" >&2; \
	fi
	@if [ ! -e $(CHROMIUM) ] && command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  echo "installing chromium (for the viewer's browser tests)" >&2; \
	  apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null \
	  || echo "chromium not installed: the viewer's browser tests will be skipped" >&2; \
	fi
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[all]"
	touch $(STAMP)

demo: env
	$(BIN)/relume demo

test: env
	$(BIN)/python -m pytest tests

# The documentation site with the API reference from the docstrings (mkdocs.yml), into build/docs/;
# warnings (a broken link, a docstring griffe cannot parse) are errors.
docs: env
	$(BIN)/mkdocs build --strict -d build/docs

bench: env
	$(BIN)/python benchmarks/bench_reconstruct.py

# Ground truth of every built-in scene (32x32 lights, 64x48 px) into data/<scene>.zarr: resumable
# (run again after an interruption) and cached (a finished store is not rendered again). Marble's
# lights are its pixels and its deep laser spots need thousands of spp: 16x12 px at 8192 spp
# (192 renders, docs/virtual-rig.md).
GROUND_TRUTH_SCENES := shadow interreflection caustic general
ground-truth: env
	mkdir -p data
	for s in $(GROUND_TRUTH_SCENES); do $(BIN)/relume scene render $$s --lights 32x32 --size 64x48 -o data/$$s.zarr || exit 1; done
	$(BIN)/relume scene render marble --size 16x12 --spp 8192 -o data/marble.zarr

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache
