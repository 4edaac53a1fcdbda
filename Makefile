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

$(STAMP): pyproject.toml
	@test -x $(PY) || python3 -m venv $(VENV)
	# torch first: the local CPU build; the project's range is then already satisfied.
	# (sed drops pip's notes about this machine's empty local indexes; pipefail keeps pip's status.)
	$(PY) -m pip install -q torch==2.13.0 2>&1 | sed '/is ignored/d'
	$(PY) -m pip install -q -e '.[dev,onnx]' 2>&1 | sed '/is ignored/d'
	$(PY) -m pip check
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	dvc repro
	$(PY) -m stages show-metrics --depth

test: $(STAMP)
	$(PY) -m pytest

clean-data:
	rm -rf data/raw/synthetic
