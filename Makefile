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

venv: $(STAMP)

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
# closed loop (observation -> proposal -> executor -> task simulation) on one held-out lift_tray
# seed of the default scene; see docs/results.md.
demo: $(STAMP)
	$(BIN)/rotri-exec demo
	$(MAKE) --no-print-directory demo-policy

demo-policy: $(STAMP)
	$(BIN)/python -c "from policy.evaluation.demo import run_policy_demo; print(run_policy_demo(task='lift_tray', seed=1000, out='out/demo')['text'])"

test: $(STAMP) system-deps
	$(BIN)/python -m pytest

test-slow: $(STAMP) system-deps
	$(BIN)/python -m pytest -m slow

bench: $(STAMP)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
