# marsnav: two commands for a newcomer — `make demo` and `make test` (each sets everything up).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEBIAN_STAMP := $(VENV)/.debian

export MPLBACKEND := Agg
export MUJOCO_GL  := osmesa
export PYOPENGL_PLATFORM := osmesa

.PHONY: venv test test-slow demo lint bench clean

venv: $(STAMP) $(DEBIAN_STAMP)

# Debian packages: the SDF validator (ign sdf -k) and OSMesa for offscreen MuJoCo rendering.
$(DEBIAN_STAMP): scripts/debian-packages.txt scripts/ensure-debian-packages.sh | $(STAMP)
	bash scripts/ensure-debian-packages.sh scripts/debian-packages.txt
	touch $@

# torch is pinned to the CPU build in pyproject.toml (an open range pulls a multi-GB CUDA build).
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip setuptools wheel
	$(BIN)/python -m pip install --quiet -e '.[ros,dev]'
	touch $@

test: venv
	$(BIN)/python -m pytest

test-slow: venv
	$(BIN)/python -m pytest -m slow

demo: venv
	$(BIN)/marsnav demo

lint: venv
	$(BIN)/ruff check marsnav tests ros_nodes

bench: venv
	$(BIN)/marsnav bench env
	$(BIN)/marsnav bench filter

clean:
	rm -rf $(VENV) build install log *.egg-info .pytest_cache runs
