# One-command set-up and runs. Everything goes through .venv, created on first use.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# Runner for the vcan tier where the host kernel has no SocketCAN, e.g.
#   make test-vcan VCAN_RUNNER=../shared/tools/vcan-vm/run
VCAN_RUNNER ?=
# Runner for the systemd tier where this host's PID 1 is not systemd or it has no SocketCAN:
#   make test-systemd SYSTEMD_RUNNER=../shared/tools/vcan-vm/run   (booted with VCAN_VM_INIT=systemd)
SYSTEMD_RUNNER ?=
# The service's install comes from wheels built here from this checkout (the guest is offline).
# In the guest, the venv (`/usr/bin/python3 -m venv` + pip install, as the README says) is made
# here on the host beforehand: pip's byte-compiling alone takes minutes under emulation.
# SYSTEMD_FULL_INSTALL=1 makes the tier do that step in the guest too (slower).
WHEELHOUSE := $(CURDIR)/systemd-out/wheelhouse
SYSTEMD_VENV := $(CURDIR)/systemd-out/venv
SYSTEMD_FULL_INSTALL ?=

.PHONY: demo test lint typecheck unit test-interop test-vcan test-systemd soak bench clean venv protos

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,sim]'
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
	$(PY) -m pytest -m "not vcan and not slow and not systemd and not interop" -q

test: lint typecheck unit

# The logs and the live view read by the tools' own clients (tests/interop, docs/logs.md
# "Other tools"): npm's @mcap/core, @mcap/support, @mcap/nodejs, protobufjs, @foxglove/ws-protocol
# (and ws) installed into a throw-away directory; PyPI's mcap and mcap-protobuf-support are
# dependencies of the package. Needs node and npm (Node.js >= 18) and the npm registry.
test-interop: $(STAMP)
	@command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1 || \
	  { echo "test-interop needs node and npm (Node.js >= 18) on PATH"; exit 1; }
	@tmp=$$(mktemp -d) && trap 'rm -rf "$$tmp"' EXIT && \
	  INTEROP_NODE_DIR="$$tmp" $(PY) -c 'import os, sys; sys.path.insert(0, "tests/interop"); \
	    from interopkit import install_node_clients; from pathlib import Path; \
	    install_node_clients(Path(os.environ["INTEROP_NODE_DIR"]))' && \
	  INTEROP_NODE_DIR="$$tmp" $(PY) -m pytest -m interop tests/interop -q -p no:cacheprovider

test-vcan: $(STAMP)
	@if [ -n "$(VCAN_RUNNER)" ]; then \
	  $(VCAN_RUNNER) '$(PY) -m pytest -m vcan tests/hil -q -p no:cacheprovider'; \
	else \
	  $(PY) -m pytest -m vcan tests/hil -q; \
	fi

# The service under real systemd (tests/systemd): installs the wheel, unit, networkd file and
# config as the README says and checks start, watchdog, reload, crash, can0 loss, stop.
# can-utils and udev come from Debian on this host (the guest runs the host's binaries).
test-systemd: $(STAMP)
	@for p in can-utils udev; do dpkg -s $$p >/dev/null 2>&1 || need="$$need $$p"; done; \
	if [ -n "$$need" ]; then echo "installing$$need"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$need >/dev/null) \
	  || echo "warning: could not install$$need; the tier will say what is missing"; fi
	rm -f $(WHEELHOUSE)/semiactive-*.whl
	$(PY) -m pip wheel -q -w $(WHEELHOUSE) .
	test -f systemd-out/calibration-run.mcap || $(PY) tests/systemd/calibration_log.py systemd-out/calibration-run.mcap
	@if [ -n "$(SYSTEMD_RUNNER)" ]; then \
	  pre=""; if [ -z "$(SYSTEMD_FULL_INSTALL)" ]; then \
	    rm -rf $(SYSTEMD_VENV) && /usr/bin/python3 -m venv $(SYSTEMD_VENV) && \
	    $(SYSTEMD_VENV)/bin/pip install -q --no-index --find-links $(WHEELHOUSE) semiactive && \
	    pre="SEMIACTIVE_SYSTEMD_VENV=$(SYSTEMD_VENV)"; fi; \
	  VCAN_VM_INIT=systemd $(SYSTEMD_RUNNER) "$$pre SEMIACTIVE_WHEELHOUSE=$(WHEELHOUSE) $(PY) -m pytest -m systemd tests/systemd -q -p no:cacheprovider --durations=0 --durations-min=2"; \
	else \
	  SEMIACTIVE_WHEELHOUSE=$(WHEELHOUSE) $(PY) -m pytest -m systemd tests/systemd -q; \
	fi

soak: $(STAMP)
	$(PY) -m pytest -m slow tests/hil -q -s

bench: $(STAMP)
	for b in bench/*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) demo-out systemd-out .mypy_cache .pytest_cache .ruff_cache

# Regenerate semiactive/recording/semiactive_log_pb2.py{,i} after editing the .proto
# (grpcio-tools and mypy-protobuf come with the test extra)
protos: $(STAMP)
	PATH=$(CURDIR)/$(VENV)/bin:$$PATH $(PY) -m grpc_tools.protoc -I semiactive/recording \
	  --python_out=semiactive/recording --mypy_out=semiactive/recording \
	  semiactive/recording/semiactive_log.proto
