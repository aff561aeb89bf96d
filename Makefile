# Two targets are the contract with a new user: `make demo` and `make test` (see README).
# Both set up everything first; a second run with nothing changed does no work.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BUILD_INPUTS := CMakeLists.txt package.xml setup.py \
	$(shell find msg riskaware_nav scripts config launch -type f -not -path '*/__pycache__/*' 2>/dev/null)

.PHONY: setup demo test lint clean

setup: install/.built

$(VENV)/.installed: requirements.txt
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

install/.built: $(VENV)/.installed $(BUILD_INPUTS)
	scripts/build.sh
	touch $@

demo: setup
	scripts/demo.sh

test: setup
	scripts/test.sh

lint: setup
	scripts/with_env.sh ruff check .

clean:
	rm -rf build install log
