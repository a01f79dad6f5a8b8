# polargeo — two commands for a newcomer: `make demo` and `make test`.
# Both create/refresh .venv, install the project with its test extras, make sure
# Debian's libllvm19 is present (Mitsuba's JIT variants need it), and run.

SHELL      := /bin/bash
PYTHON     ?= python3
VENV       := .venv
PY         := $(VENV)/bin/python
LLVM_LIB   ?= /usr/lib/x86_64-linux-gnu/libLLVM-19.so
PYTEST_ARGS ?= -n 2
SEED       ?= 1
TEST_FILES ?= $(wildcard tests/test_*.py)

export DRJIT_LIBLLVM_PATH := $(LLVM_LIB)
# Deterministic, quiet JAX on CPU.
export JAX_PLATFORMS := cpu
export XLA_PYTHON_CLIENT_PREALLOCATE := false

.PHONY: demo test test-shuffled test-isolated install llvm clean bench results

install: $(VENV)/.installed llvm

$(VENV)/.installed: pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch is pinned to the CPU build (an unpinned torch pulls GBs of CUDA).
	$(PY) -m pip install -q -e '.[test]'
	@touch $@

llvm:
	@if [ ! -e "$(LLVM_LIB)" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Debian's libllvm19 (needed by Mitsuba's JIT variants)"; \
	    (apt-get install -y -qq libllvm19 >/dev/null 2>&1 || \
	     (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19)) || \
	    { echo "error: could not install libllvm19; run: sudo apt-get install libllvm19"; exit 1; }; \
	  else \
	    echo "error: $(LLVM_LIB) is missing; run: sudo apt-get install libllvm19"; exit 1; \
	  fi; \
	fi

test: install
	$(PY) -m pytest $(PYTEST_ARGS)

# The whole suite in a shuffled order (files, then the tests inside each): no test may
# depend on another having run first. `make test-shuffled SEED=7` replays an order.
test-shuffled: install
	$(PY) -m pytest $(PYTEST_ARGS) -p no:cacheprovider --order random:$(SEED)

# Each test file in its own pytest process: no file may depend on what another imported
# or configured. Lists the files that fail and exits non-zero if any did.
test-isolated: install
	@failed=(); for f in $(TEST_FILES); do \
	  start=$$SECONDS; \
	  if out=$$($(PY) -m pytest -q -p no:cacheprovider "$$f" 2>&1); then \
	    echo "ok   $$f ($$((SECONDS - start)) s)"; \
	  else \
	    failed+=("$$f"); echo "FAIL $$f ($$((SECONDS - start)) s)"; echo "$$out" | grep -E '^(E  |FAILED|ERROR)' | head -n 30 | sed 's/^/     /'; \
	  fi; \
	done; \
	if [ $${#failed[@]} -gt 0 ]; then echo "failed in isolation: $${failed[*]}"; exit 1; fi; \
	echo "every test file passes on its own"

demo: install
	$(VENV)/bin/polargeo demo --out demo_out

results: install
	$(VENV)/bin/polargeo report

bench: install
	@for b in bench/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) demo_out .pytest_cache
