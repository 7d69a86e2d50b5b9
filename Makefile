# trackerpose_ros: one command to set up and run the rig, one to set up and pass the tests.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(VENV)/bin
DEMO_SECONDS ?= 5

.PHONY: setup demo test lint bench experiments colcon clean

# The modules setup.py compiles with mypyc (trackerpose_ros/compilation.py): editing one
# rebuilds (until then the package runs their sources, with a warning).
COMPILED_SOURCES := $(wildcard trackerpose_ros/core/*.py) trackerpose_ros/sim/rig.py \
    trackerpose_ros/sim/scenario_feed.py trackerpose_ros/calibration/nest_scenario.py

setup: $(VENV)/.installed

$(VENV)/.installed: setup.py pyproject.toml $(COMPILED_SOURCES)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

demo: setup
	rm -rf out/demo
	$(BIN)/trackerpose rig --config config/rig.yaml --clock lockstep --compose \
	    --duration $(DEMO_SECONDS) --record out/demo/bag
	$(BIN)/trackerpose report out/demo/bag --out out/demo/report

lint: setup
	$(BIN)/ruff check trackerpose_ros test examples

test: lint
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/trackerpose bench

experiments: setup
	$(BIN)/trackerpose experiment all --out out/experiments

colcon: setup
	. $(BIN)/activate && colcon build --base-paths . --build-base build --install-base install

clean:
	rm -rf build install log out .pytest_cache
