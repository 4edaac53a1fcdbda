# Two set-up-free entry points for a fresh machine: `make demo` and `make test`.
SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -c
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export DVC_NO_ANALYTICS := 1
# DVC runs stage commands through the shell using PATH: put the venv first so stages use its python.
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)

.PHONY: demo test install clean-data

# uv installs into the venv (~10 s for the project's dependencies against pip's ~75 s); torch first, from the
# machine's local CPU wheel where PIP_FIND_LINKS names its folder, so the project's range is then satisfied.
# --compile-bytecode as pip does: without .pyc files (and with PYTHONDONTWRITEBYTECODE set, as here) every
# stage would compile torch & co. from source at import (torch: 2.8 s instead of 1.3 s, per process).
UV_VERSION := 0.13.15
FIND_LINKS := $(if $(PIP_FIND_LINKS),--find-links $(PIP_FIND_LINKS))
UV := $(VENV)/bin/uv

$(STAMP): pyproject.toml
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q uv==$(UV_VERSION) 2>&1 | sed '/is ignored/d'
	$(UV) pip install -q --compile-bytecode --python $(PY) $(FIND_LINKS) torch==2.13.0
	$(UV) pip install -q --compile-bytecode --python $(PY) -e '.[dev,onnx]'
	$(UV) pip check --python $(PY)
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	dvc repro
	$(PY) -m stages show-metrics --depth
	$(PY) -m stages show-metrics --timings

test: $(STAMP)
	$(PY) -m pytest

clean-data:
	rm -rf data/raw/synthetic
