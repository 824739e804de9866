# smartbrake: the two commands of the README are `make demo` and `make test`.
# Each creates .venv, installs the package into it, builds the FMUs and runs its job.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# Two set-ups: the runtime one (`make demo`: the package and its dependencies only) and the test
# one (`make test`, `make lint`: adds the `test` extra). The package is installed editable in
# setuptools' strict mode, a link tree laid out as the wheel is (mypy and IDEs resolve
# `smartbrake.*` through it); a file added or removed needs the tree relaid, so the install
# depends on the list of the package's files (rewritten only when it changes) as well as on
# pyproject.toml and setup.py; the C step loop (master/*.c) is compiled by the install.
STAMP      := $(VENV)/.installed-stamp
TEST_STAMP := $(VENV)/.installed-test-stamp
FILE_LIST  := build/package-files.txt
_ := $(shell mkdir -p build && find smartbrake fmu_src controller master hil scenarios -type f \
       -not -path '*/__pycache__/*' -not -name '*.so' -not -name '*.pyd' 2>/dev/null | sort > $(FILE_LIST).new \
       && (cmp -s $(FILE_LIST).new $(FILE_LIST) || mv $(FILE_LIST).new $(FILE_LIST)); rm -f $(FILE_LIST).new)
# setuptools' notice that a strict editable install was made is not a problem to report.
EDITABLE   := --config-settings editable_mode=strict
PIP        := PYTHONWARNINGS="ignore:Editable installation" $(BIN)/pip

.PHONY: all demo test lint docs fmus sanitize system-deps clean

all: fmus

$(BIN)/python:
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "smartbrake needs Python >= 3.11")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(STAMP): pyproject.toml setup.py build_backend.py $(FILE_LIST) $(wildcard master/*.c) | $(BIN)/python
	$(PIP) install --quiet -e . $(EDITABLE)
	@touch $@

$(TEST_STAMP): $(STAMP)
	$(PIP) install --quiet -e '.[test]' $(EDITABLE)
	@touch $@

# ecospy (a third-party co-simulation engine the tests compare with) needs Debian's libtbb12.
# The win64 and aarch64-linux binaries need the cross compilers, their tests wine and qemu-user
# (Debian package: command it provides).
CROSS_DEPS := gcc-mingw-w64-x86-64:x86_64-w64-mingw32-gcc gcc-aarch64-linux-gnu:aarch64-linux-gnu-gcc \
              wine64:wine qemu-user:qemu-aarch64 cmake:cmake
system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libtbb.so.12'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing libtbb12 for ecospy"; \
	    (apt-get install -y -qq libtbb12 >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq libtbb12 >/dev/null)); \
	  else echo "note: libtbb12 is missing; the ecospy tests will be skipped"; fi; \
	fi
	@missing=""; for dep in $(CROSS_DEPS); do \
	  command -v "$${dep#*:}" >/dev/null || missing="$$missing $${dep%%:*}"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing$$missing for the win64/aarch64 binaries and their tests"; \
	    (apt-get install -y -qq $$missing >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq $$missing >/dev/null)) \
	      || echo "note: could not install$$missing; those binaries or tests will be skipped"; \
	  else echo "note:$$missing missing; the win64/aarch64 binaries or their tests will be skipped"; fi; \
	fi
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && apt-get install -y -qq chromium >/dev/null 2>&1; } || echo "note: chromium is missing; the report rendering test will be skipped"

fmus: $(TEST_STAMP)
	$(BIN)/smartbrake build

sanitize: $(TEST_STAMP)
	$(BIN)/smartbrake build --sanitize

demo: $(STAMP)
	$(BIN)/smartbrake demo

# PYTEST_RC_FILE=path: also write pytest's exit code there (.ci/run returns it; make's own is 2).
test: $(TEST_STAMP) system-deps
	$(BIN)/smartbrake build
	$(BIN)/smartbrake build --sanitize
	@rc=0; $(BIN)/python -m pytest -q || rc=$$?; \
	  if [ -n "$(PYTEST_RC_FILE)" ]; then echo $$rc > "$(PYTEST_RC_FILE)"; fi; exit $$rc

# The Sphinx site, every warning an error; -E reads every page again, so that a warning of an
# unchanged page is not hidden by the last build. tests/test_docs.py runs this target.
DOCS_OUT ?= docs/_build/html
docs: $(TEST_STAMP)
	$(BIN)/python -m sphinx -W --keep-going -E -q -b html docs $(DOCS_OUT)

# ruff's rules and mypy's options are in pyproject.toml. mypy runs outside the repository root,
# where ./smartbrake/ (the top-level modules only) would shadow the installed package; not
# incremental: its cache misses a module added to the link tree.
lint: $(TEST_STAMP)
	$(BIN)/ruff check .
	cd $(VENV) && bin/mypy --config-file ../pyproject.toml --no-incremental -p smartbrake

clean:
	rm -rf build out
