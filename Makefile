# Build/test entry points for attitude_predictor (ROS 2 Jazzy, ament_python).

SHELL := /bin/bash
.DEFAULT_GOAL := test

PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := $(CURDIR)/.venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

DEMO_DOMAIN_ID ?= 42
TEST_DOMAIN_ID ?= 57

# Common environment for every recipe that may touch ROS.
ROS_ENV = AMENT_PREFIX_PATH=$(VENV) \
	ROS_LOG_DIR=$(CURDIR)/.ros_log \
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
	PYTHONDONTWRITEBYTECODE=1 \
	PATH=$(BIN):$$PATH

.PHONY: venv test test-loaded test-slow demo bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -r requirements.txt
	$(BIN)/python -m pip install --no-deps --no-build-isolation -e .
	$(BIN)/python -m attitude_predictor.compile_cache
	@touch $@

test: venv
	$(ROS_ENV) ROS_DOMAIN_ID=$(TEST_DOMAIN_ID) $(BIN)/ruff check attitude_predictor test
	$(ROS_ENV) ROS_DOMAIN_ID=$(TEST_DOMAIN_ID) $(BIN)/mypy --strict attitude_predictor
	$(ROS_ENV) ROS_DOMAIN_ID=$(TEST_DOMAIN_ID) $(BIN)/lint-imports
	# the ROS tests in a pytest process of their own: their DDS participants and node
	# processes start after everything else has finished
	$(ROS_ENV) ROS_DOMAIN_ID=$(TEST_DOMAIN_ID) $(BIN)/python -m pytest -q --ignore=test/ros
	# processes compiling the same kernels at once (the dispersion's workers) can drop each
	# other's numba cache entries: restore what the node processes load before they start
	$(ROS_ENV) $(BIN)/python -m attitude_predictor.compile_cache
	$(ROS_ENV) ROS_DOMAIN_ID=$(TEST_DOMAIN_ID) $(BIN)/python -m pytest -q test/ros

# make test while two Python busy loops keep both cores busy (the hog stops however the
# run ends: the trap, or by itself once this shell has gone)
test-loaded: venv
	@$(BIN)/python test/ros/cpu_hog.py --workers 2 --watch $$$$ & hog=$$!; \
	trap 'kill $$hog 2>/dev/null; wait $$hog 2>/dev/null' EXIT; \
	echo "cpu hog $$hog: 2 busy loops"; cat /proc/loadavg; \
	$(MAKE) --no-print-directory test

test-slow: venv
	$(ROS_ENV) ROS_DOMAIN_ID=$(TEST_DOMAIN_ID) $(BIN)/python -m pytest -q -m slow

demo: venv
	$(ROS_ENV) ROS_DOMAIN_ID=$(DEMO_DOMAIN_ID) $(BIN)/attitude-predictor paper --table 1
	$(ROS_ENV) ROS_DOMAIN_ID=$(DEMO_DOMAIN_ID) $(BIN)/attitude-predictor demo

bench: venv
	$(ROS_ENV) ROS_DOMAIN_ID=$(DEMO_DOMAIN_ID) $(BIN)/attitude-predictor bench

clean:
	rm -rf $(VENV) build install log .ros_log .mypy_cache .ruff_cache .pytest_cache .hypothesis reports
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
	find . -maxdepth 2 -name '*.egg-info' -type d -prune -exec rm -rf {} +
