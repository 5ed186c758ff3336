# make demo | make test | make bench | make experiments -- each creates .venv when missing.
VENV   := .venv
PY     := $(VENV)/bin/python
PYTEST := $(VENV)/bin/pytest
SOURCES := $(shell find smc_ros sim msg_bridge scripts config launch -type f \
             -not -name '*.pyc' -not -path '*/__pycache__/*' 2>/dev/null) \
           pyproject.toml setup.py setup.cfg package.xml resource/smc_ros

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: all demo test bench experiments venv clean

all: test

# Third-party dependencies: reinstalled only when pyproject.toml changes.
$(VENV)/.deps: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip 'setuptools>=70.1' wheel
	$(PY) -m pip install -q --no-build-isolation '.[dev]'
	touch $@

# The package itself (non-editable: pip installs the data files ros2 run needs).
$(VENV)/.installed: $(VENV)/.deps $(SOURCES)
	$(PY) -m pip install -q --no-deps --no-build-isolation --force-reinstall .
	rm -rf build
	touch $@

venv: $(VENV)/.installed

demo: $(VENV)/.installed
	$(VENV)/bin/smc-ros demo --duration 60 --out runs

test: $(VENV)/.installed
	$(PYTEST) -q

bench: $(VENV)/.installed
	$(PY) bench/run.py

experiments: $(VENV)/.installed
	$(PYTEST) -q -m slow

clean:
	rm -rf $(VENV) build *.egg-info
