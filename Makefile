# Every target creates .venv (if missing) and installs the project into it.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo demo-policy test test-slow bench venv system-deps clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[dev,service,ray,hf]"
	touch $(STAMP)

# numba compiles the kernels into __pycache__ beside their sources: build that cache once
# after the install (and again when a source changes), so no plan ever waits for a compile.
# The stamp lives in the cache's folder, so a tree without the cache warms again.
WARM := rotri_exec/__pycache__/.warmed
$(WARM): $(STAMP) $(shell find rotri_exec policy -name '*.py' 2>/dev/null)
	$(BIN)/rotri-exec warmup
	@mkdir -p $(dir $(WARM)) && touch $(WARM)

venv: $(WARM)

# Debian's chromium for the browser tests (meshcat page, audit report). Installed where
# missing and possible (root + apt-get); the tests skip with a reason where it cannot exist.
system-deps:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing chromium (browser tests)"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	      || echo "warning: chromium could not be installed; browser tests will be skipped"; \
	  else echo "warning: chromium missing and not installable here; browser tests will be skipped"; fi; }

# The bundled proposal through the executor, then the shipped tiny RoTri-Diff checkpoint in the
# closed loop (observation -> proposal -> executor -> task simulation) on a held-out lift_tray
# seed of the default scene that it solves; the last line says SUCCESS or FAILURE.
# `make demo-policy SEED=1000` shows a test seed the shipped policy fails.
demo: $(WARM)
	$(BIN)/rotri-exec demo
	$(BIN)/rotri-exec policy-demo

SEED ?= 1001
demo-policy: $(WARM)
	$(BIN)/rotri-exec policy-demo --seed $(SEED)

test: $(WARM) system-deps
	$(BIN)/python -m pytest

test-slow: $(WARM) system-deps
	$(BIN)/python -m pytest -m slow

bench: $(WARM)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
