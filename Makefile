# The newcomer's two commands are `make demo` and `make test` (README.md); CI runs `make test`.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(shell cat pyproject.toml constraints.txt | sha1sum | cut -c1-12)
DEMO_OUT ?= runs/demo

.PHONY: setup demo test layout lint typecheck unit vm-test bench system-deps clean install uninstall

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[test,cluster]'
	rm -f $(VENV)/.installed-* && touch $@

setup: $(STAMP)

system-deps:
	scripts/install-system-deps

## demo: the daemon against the simulated plant (lockstep), with its report: the 3-DoF arm's
## showcase (contact, collision, reset, constraint) and the 7-DoF arm on three CAN buses
demo: setup
	$(BIN)/safehrc sim --config config/planar3.yaml --scenario config/scenarios/showcase.yaml --out $(DEMO_OUT)/planar3
	$(BIN)/safehrc sim --config config/lwr4plus.yaml --scenario config/scenarios/showcase-lwr4plus.yaml --out $(DEMO_OUT)/lwr4plus
	$(BIN)/safehrc report $(DEMO_OUT)/planar3 $(DEMO_OUT)/lwr4plus --out $(DEMO_OUT)/report.html

## layout: the package as Python imports it (safehrc.*, pyproject.toml's package-dir map), as
## a tree of symlinks in build/typecheck: mypy and import-linter read it (on the source folders
## every `from safehrc…` import is unresolved). Paths in their messages read
## build/typecheck/safehrc/… for service/…, drivers/, sim_plant/.
layout: setup
	rm -rf build/typecheck && mkdir -p build/typecheck/safehrc
	ln -s $(CURDIR)/service/* build/typecheck/safehrc/
	ln -s $(CURDIR)/drivers build/typecheck/safehrc/drivers
	ln -s $(CURDIR)/sim_plant build/typecheck/safehrc/sim_plant

## lint: ruff (lint + format) and the import layers (import-linter, pyproject.toml)
lint: layout
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	cd build/typecheck && PYTHONPATH=. $(CURDIR)/$(BIN)/lint-imports $(CURDIR)/pyproject.toml --no-cache

typecheck: layout
	$(BIN)/mypy

unit: setup
	$(BIN)/pytest -q -m "not vm"

## vm-test: the SocketCAN suite on vcan0 inside a virtme-ng VM (Debian's stock kernel)
vm-test: setup system-deps
	scripts/vm-test tests/vm tests/unit/drivers/test_canopen_interop.py -m vm

## test: everything CI runs — lint, types, the suite (netns included), the VM suite
test: setup system-deps lint typecheck unit vm-test

## bench: every benchmark (≈ 1 h on 2 cores; realtime ones need root for the netns),
## each leaving runs/bench/NAME.json and .log, then the tables of README.md and docs/results.md
bench: setup
	$(BIN)/safehrc bench all --out runs/bench

clean:
	rm -rf runs build *.egg-info .pytest_cache .mypy_cache .ruff_cache

## install: (root) the daemon as a systemd service — see systemd/README.md. Never enables or
## starts it: the first power-up is a deliberate, supervised step.
INSTALL_DIR := /opt/safehrc
UNIT_DIR := /etc/systemd/system
ETC_DIR := /etc/safehrc

install:
	@test "$$(id -u)" = 0 || { echo "make install must run as root" >&2; exit 1; }
	@test "$$(realpath .)" != "$(INSTALL_DIR)" || { echo "run from a checkout, not $(INSTALL_DIR)" >&2; exit 1; }
	getent group safehrc >/dev/null || groupadd --system safehrc
	getent passwd safehrc >/dev/null || useradd --system --gid safehrc --no-create-home \
		--home-dir /var/lib/safehrc --shell /usr/sbin/nologin safehrc
	install -d -m 0755 $(INSTALL_DIR)
	tar --exclude=./.venv --exclude=./.git --exclude=./runs --exclude='*.egg-info' \
		--exclude=__pycache__ --exclude=./.mypy_cache --exclude=./.ruff_cache \
		--exclude=./.pytest_cache -cf - . | tar -C $(INSTALL_DIR) -xf -
	$(MAKE) -C $(INSTALL_DIR) setup PYTHON=$(PYTHON)
	chown -R root:root $(INSTALL_DIR)
	install -d -o safehrc -g safehrc -m 0750 /var/lib/safehrc /var/lib/safehrc/numba-cache
	for c in planar3 lwr4plus; do runuser -u safehrc -- env NUMBA_CACHE_DIR=/var/lib/safehrc/numba-cache \
		$(INSTALL_DIR)/.venv/bin/safehrc kernels --config $(INSTALL_DIR)/config/$$c.yaml || exit 1; done
	install -m 0644 systemd/safehrc.service systemd/safehrc-can@.service $(UNIT_DIR)/
	install -d -m 0755 $(ETC_DIR)
	test -e $(ETC_DIR)/safehrc.env || install -m 0644 systemd/safehrc.env $(ETC_DIR)/safehrc.env
	systemctl daemon-reload
	@echo "installed; not enabled, not started. Next: systemd/README.md, 'First power-up'."

## uninstall: (root) stop (graceful: torque ramped to zero), disable, remove units and
## $(INSTALL_DIR); /etc/safehrc, /var/lib/safehrc, /var/log/safehrc and the user are kept.
uninstall:
	@test "$$(id -u)" = 0 || { echo "make uninstall must run as root" >&2; exit 1; }
	-systemctl disable --now safehrc.service
	-systemctl disable --now safehrc-can@can0.service
	rm -f $(UNIT_DIR)/safehrc.service $(UNIT_DIR)/safehrc-can@.service
	systemctl daemon-reload
	rm -rf $(INSTALL_DIR)
	@echo "removed; kept $(ETC_DIR), /var/lib/safehrc, /var/log/safehrc and user safehrc"
