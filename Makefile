# pourgen: `make demo` and `make test` each set everything up themselves on a fresh clone.
PY ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TORCH := torch==2.13.0

.PHONY: setup demo test bench lint clean assets pathtrace browser

setup: $(STAMP)

# Torch goes first and pinned: an unpinned torch pulls a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet $(TORCH)
	$(BIN)/pip install --quiet -e '.[sim,render,train,ray,dev]'
	touch $(STAMP)

demo: setup
	$(BIN)/python -m pourgen.demo

test: setup browser
	$(BIN)/python -m pytest -q tests

# Debian's chromium, for the dataset report's headless-browser test (tests/pipeline/test_report.py,
# which skips in one line without a browser). Installed where apt-get runs as root; never fails.
browser:
	@command -v chromium >/dev/null || command -v chromium-browser >/dev/null || \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "installing chromium (apt-get) for the report's browser test"; \
	  { apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1 || \
	    { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1; }; } || \
	  echo "make browser: apt-get could not install chromium: the report's browser test will skip"; \
	else echo "make browser: no chromium (apt-get install chromium as root): the report's browser test will skip"; fi

bench: setup
	$(BIN)/python bench/run_all.py

# Re-extract assets/environments/ from Debian's blender-data package (see assets/README.md).
assets: setup
	$(BIN)/pip install --quiet -e '.[assets]'
	$(BIN)/python assets/extract_environments.py

# Our renders against Mitsuba 3's path tracer (bench/bench_pathtrace.py). Mitsuba's LLVM
# variant needs Debian's libllvm19 (Mesa's LLVM 15 aborts it): checked first, in one line.
LIBLLVM19 := /usr/lib/x86_64-linux-gnu/libLLVM-19.so
pathtrace: setup
	@test -n "$$DRJIT_LIBLLVM_PATH" -o -f $(LIBLLVM19) || { echo "make pathtrace: needs Debian's libllvm19 ($(LIBLLVM19)): sudo apt-get install libllvm19 (or set DRJIT_LIBLLVM_PATH to a libLLVM >= 16)" >&2; exit 2; }
	$(BIN)/pip install --quiet -e '.[pathtrace]'
	$(BIN)/python bench/bench_pathtrace.py

lint: setup
	$(BIN)/ruff check pourgen train tests bench

clean:
	rm -rf $(VENV) out runs .pytest_cache
