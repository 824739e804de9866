# smartbrake: the two commands of the README are `make demo` and `make test`.
# Each creates .venv, installs the package into it, builds the FMUs and runs its job.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp



.PHONY: all demo test fmus sanitize system-deps clean

all: fmus

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "smartbrake needs Python >= 3.11")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	@touch $@

# ecospy (a third-party co-simulation engine the tests compare with) needs Debian's libtbb12.
system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libtbb.so.12'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing libtbb12 for ecospy"; \
	    (apt-get install -y -qq libtbb12 >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq libtbb12 >/dev/null)); \
	  else echo "note: libtbb12 is missing; the ecospy tests will be skipped"; fi; \
	fi

fmus: $(STAMP)
	$(BIN)/smartbrake build

sanitize: $(STAMP)
	$(BIN)/smartbrake build --sanitize

demo: $(STAMP)
	$(BIN)/smartbrake demo

test: $(STAMP) system-deps
	$(BIN)/smartbrake build
	$(BIN)/smartbrake build --sanitize
	$(BIN)/python -m pytest -q

clean:
	rm -rf build out
