# marsnav: two commands for a newcomer — `make demo` and `make test` (each sets everything up).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEBIAN_STAMP := $(VENV)/.debian

# Python's bytecode cache on, whatever the environment says: with PYTHONDONTWRITEBYTECODE set,
# every process of the suite (each pytest worker rewriting the test modules, each ROS node, each
# `marsnav` subprocess) compiles marsnav from source again, about 5 s of CPU a worker and 0.1 s a
# process. The caches are __pycache__/ directories, which git ignores.
unexport PYTHONDONTWRITEBYTECODE
export MPLBACKEND := Agg
export MUJOCO_GL  := osmesa
export PYOPENGL_PLATFORM := osmesa

DART_DIR := native/dart_plant
DART_LIB := $(DART_DIR)/build/libmarsnav_dart.so

# The second ROS distribution: Jazzy from wheels beside the slim install (no torch, MuJoCo, Ray),
# the way a ROS user installs marsnav next to ROS. `make test-jazzy` runs the ROS tests there.
JAZZY_VENV  := .venv-jazzy
JAZZY_BIN   := $(JAZZY_VENV)/bin
JAZZY_STAMP := $(JAZZY_VENV)/.installed
# The suite runs on every core (pytest-xdist); each ROS test holds a ROS domain of its own (a lease
# in marsnav.deploy.graph), so tests on two workers never hear each other. Work stealing: a worker
# that runs out takes the rest of the other's queue, so neither sits idle while the other still
# has a minute of tests (the ROS tests' times vary too much for an even split up front).
PYTEST_WORKERS ?= 2
PYTEST_PARALLEL = -n $(PYTEST_WORKERS) --dist worksteal
# The ROS tests: every test module that carries the `ros` marker.
ROS_TESTS = $(shell grep -l 'pytest.mark.ros' tests/test_*.py)

.PHONY: venv venv-jazzy dart test test-slow test-jazzy demo lint bench dist clean

venv: $(STAMP) $(DEBIAN_STAMP) $(DART_LIB)

dart: $(DART_LIB)

# The DART back end (marsnav.sim.dart): Gazebo Fortress's physics, ign-physics5 + dartsim, from
# the Debian packages; a small C++ library loaded through ctypes. The checkout's build, which the
# editable install uses (a wheel compiles the same CMake project into marsnav/_native/ itself,
# pyproject.toml's [tool.scikit-build]); MARSNAV_DART=ON: here the packages are required.
$(DART_LIB): $(DART_DIR)/CMakeLists.txt $(DART_DIR)/src/marsnav_dart.cpp $(DART_DIR)/include/marsnav_dart.h | $(DEBIAN_STAMP)
	cmake -S $(DART_DIR) -B $(DART_DIR)/build -DCMAKE_BUILD_TYPE=Release -DMARSNAV_DART=ON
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
	$(BIN)/python -m pip install --quiet -e '.[all,dev]'
	touch $@

venv-jazzy: $(JAZZY_STAMP)

$(JAZZY_STAMP): pyproject.toml
	test -x $(JAZZY_BIN)/python || $(PYTHON) -m venv $(JAZZY_VENV)
	$(JAZZY_BIN)/python -m pip install --quiet --upgrade pip setuptools wheel
	$(JAZZY_BIN)/python -m pip install --quiet -e '.[ros-jazzy,test]'
	touch $@

# The default suite (ROS 2 Kilted in .venv), then the ROS tests again against Jazzy.
test: venv
	$(BIN)/python -m pytest $(PYTEST_PARALLEL)
	$(MAKE) --no-print-directory test-jazzy

test-slow: venv
	$(BIN)/python -m pytest -m slow

# The ROS tests against Jazzy and the slim install; tests that need MuJoCo skip there, saying so.
test-jazzy: $(JAZZY_STAMP)
	$(JAZZY_BIN)/python -m pytest $(PYTEST_PARALLEL) -m 'ros and not slow' $(ROS_TESTS)

demo: venv
	$(BIN)/marsnav demo

lint: venv
	$(BIN)/ruff check marsnav tests ros_nodes scripts

bench: venv
	$(BIN)/marsnav bench env
	$(BIN)/marsnav bench filter

# The sdist and the wheel (package data: the policies, both worlds, configs/, the ROS package; the
# DART plant marsnav/_native/libmarsnav_dart.so where the Debian packages are), checked.
dist: venv
	rm -rf dist
	$(BIN)/python -m build --outdir dist .
	$(BIN)/twine check --strict dist/*

clean:
	rm -rf $(VENV) $(JAZZY_VENV) build dist install log *.egg-info .pytest_cache runs $(DART_DIR)/build
