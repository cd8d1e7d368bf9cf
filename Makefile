# The standalone route: a virtual environment at .venv with ROS 2 Jazzy as
# Python wheels (requirements-ros.txt) and this package installed into it the
# way a user gets it, `pip install .` (a regular install, not editable: only a
# regular install puts the ament index entry and the `ros2 run` executables
# under .venv/share and .venv/lib/delayed_arm_sim; see setup.py).
#
#   make install   create/refresh .venv (quick when nothing changed)
#   make run       the paper's experiment into runs/paper
#   make test      the test suite
#   make test-fast the tests that start no process and no rclpy context (pytest.ini)
#   make lint      ruff (lint; format check on FORMATTED) and mypy on the cores and the law
#   make bench     the speed benchmark
#   make clean     remove .venv and build leftovers (keeps runs/)
#
# Which copy the tests import: pytest runs with .venv's Python from the repo
# root, so `import delayed_arm_sim` in a test is the source tree; executables
# the tests start (.venv/bin/delayed-arm, .venv/lib/delayed_arm_sim/*) run the
# installed copy.  The two are the same code because the install stamp below
# depends on every source file, and `make test` refreshes it first.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check

PACKAGES := delayed_arm_sim reference_gen adaptive_nn_controller
# every module, the parameter table, and the directories (a removed module
# changes its directory)
SOURCES := $(shell find $(PACKAGES) \( -name __pycache__ -prune \) -o \( -name '*.py' -o -name '*.yaml' -o -type d \) -print) \
	$(wildcard config/*.yaml config/sweeps/*.yaml launchers/*) resource/delayed_arm_sim \
	urdf/two_link_arm.urdf docs/foxglove/layout.json
PACKAGING := setup.py setup.cfg pyproject.toml package.xml

.PHONY: install run test test-fast lint bench clean

# `ruff format --check` covers these files for now (the rest of the tree is
# being reworked in parallel; add files here as they are formatted).
FORMATTED := delayed_arm_sim/core/params.py delayed_arm_sim/ros/parameters.py \
	delayed_arm_sim/ros/main.py delayed_arm_sim/ros/executor.py \
	test/test_ros_citizen.py test/test_docs.py test/test_progress.py test/test_params.py \
	test/test_node_params.py test/test_config_paper.py
# mypy: the ROS-free cores and the law
TYPED := delayed_arm_sim/core adaptive_nn_controller/law.py reference_gen/reference.py

install: $(VENV)/.installed

$(PY):
	$(PYTHON) -m venv $(VENV)

# Dependencies from the registries: ROS wheels, the package's requirements
# and test extras, and the build backend (so that re-installs below need no
# network).  Redone only when a requirement list changes.
$(VENV)/.deps: requirements-ros.txt $(PACKAGING) | $(PY)
	rm -rf build
	$(PIP) install -r requirements-ros.txt 'setuptools>=70.1,<80' '.[test]'
	touch $@

# The package itself, re-installed (without dependencies) on any change.
# (build/ goes first: setuptools would put a stale copy of a removed module
# from build/lib into the wheel.  The in-tree egg-info goes after: at the repo
# root it would shadow the installed metadata for `python -m`/`-c` programs.)
$(VENV)/.installed: $(VENV)/.deps $(SOURCES)
	rm -rf build
	$(PIP) install --quiet --no-deps --force-reinstall --no-build-isolation .
	rm -rf build *.egg-info
	# the cores compiled into the installed copy's numba cache, once per install,
	# so that no first run or sweep waits for it (-P: the installed copy)
	$(PY) -P -c "from delayed_arm_sim.run.headless import compile_cores; compile_cores(say=print)"
	touch $@

run: install
	$(VENV)/bin/delayed-arm run --config config/paper.yaml --out runs/paper --force

test: install
	$(PY) -m pytest -q -p no:cacheprovider test

# the cores, the parameters, the codecs and the report, from the source tree:
# no re-install, as nothing runs the installed copy
test-fast: $(VENV)/.deps
	$(PY) -m pytest -q -p no:cacheprovider -m "not (ros or processes or packaging)" test

lint: $(VENV)/.deps
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check $(FORMATTED)
	$(VENV)/bin/mypy $(TYPED)

bench: install
	$(PY) -m benchmarks.bench

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis
	find $(PACKAGES) test -name __pycache__ -type d -prune -exec rm -rf {} +
