# One-command set-up and runs. Everything goes through .venv, created on first use.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# Runner for the vcan tier where the host kernel has no SocketCAN, e.g.
#   make test-vcan VCAN_RUNNER=../shared/tools/vcan-vm/run
VCAN_RUNNER ?=

.PHONY: demo test lint typecheck unit test-vcan soak bench clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	@command -v systemd-analyze >/dev/null 2>&1 || { \
	  echo "installing systemd (for systemd-analyze verify)"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq systemd >/dev/null) \
	  || echo "warning: could not install systemd; the unit-verify test will say so"; }
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/semiactive hil demo --out demo-out

lint: $(STAMP)
	$(VENV)/bin/ruff check semiactive tests bench
	$(VENV)/bin/ruff format --check semiactive tests bench

typecheck: $(STAMP)
	$(VENV)/bin/mypy

unit: $(STAMP)
	$(PY) -m pytest -m "not vcan and not slow" -q

test: lint typecheck unit

test-vcan: $(STAMP)
	@if [ -n "$(VCAN_RUNNER)" ]; then \
	  $(VCAN_RUNNER) '$(PY) -m pytest -m vcan tests/hil -q -p no:cacheprovider'; \
	else \
	  $(PY) -m pytest -m vcan tests/hil -q; \
	fi

soak: $(STAMP)
	$(PY) -m pytest -m slow tests/hil -q -s

bench: $(STAMP)
	for b in bench/*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) demo-out .mypy_cache .pytest_cache .ruff_cache
