# marsnav: two commands for a newcomer — `make demo` and `make test` (each sets everything up).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEBIAN_STAMP := $(VENV)/.debian

export MPLBACKEND := Agg
export MUJOCO_GL  := osmesa
export PYOPENGL_PLATFORM := osmesa

DART_DIR := native/dart_plant
DART_LIB := $(DART_DIR)/build/libmarsnav_dart.so

.PHONY: venv dart test test-slow demo lint bench clean

venv: $(STAMP) $(DEBIAN_STAMP) $(DART_LIB)

dart: $(DART_LIB)

# The DART back end (marsnav.sim.dart): Gazebo Fortress's physics, ign-physics5 + dartsim, from
# the Debian packages; a small C++ library loaded through ctypes.
$(DART_LIB): $(DART_DIR)/CMakeLists.txt $(DART_DIR)/src/marsnav_dart.cpp $(DART_DIR)/include/marsnav_dart.h | $(DEBIAN_STAMP)
	cmake -S $(DART_DIR) -B $(DART_DIR)/build -DCMAKE_BUILD_TYPE=Release
	cmake --build $(DART_DIR)/build -j

# Debian packages: the SDF validator (ign sdf -k), OSMesa for offscreen MuJoCo rendering, and
# Gazebo Fortress's physics (ign-physics5 + dartsim) with the tools to build against it.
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
	rm -rf $(VENV) build install log *.egg-info .pytest_cache runs $(DART_DIR)/build
