# tsr-sil: `make demo` (set up + chapter scenario, recorded), `make test` (set up + tests),
# `make test-stress` (the whole suite with two busy loops on the CPU).
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PKGS := tsr_msgs_py tsr_plant tsr_planner tsr_controller tsr_sil
PKG_FILES := $(shell find src -type f -not -path '*/__pycache__/*' -not -path '*/build/*' -not -path '*.egg-info/*' -not -name '*.pyc' 2>/dev/null)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export ROS_LOG_DIR ?= $(abspath build/ros_log)
ROS_DOMAIN_ID ?= $(shell echo $$(( ($$$$ % 45) + 10 )))
export ROS_DOMAIN_ID

.PHONY: install test test-stress demo bench clean

# REQS=requirements.txt installs the runtime only (no tests); the default adds the test requirements.
REQS ?= requirements-test.txt
$(VENV)/.deps: requirements.txt requirements-test.txt
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --disable-pip-version-check -r $(REQS)
	touch $@

$(STAMP): $(VENV)/.deps $(PKG_FILES)
	rm -rf src/*/build src/*/*.egg-info
	$(VPY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall $(addprefix ./src/,$(PKGS))
	touch $@

install: $(STAMP)

test: install
	$(VPY) -m pytest -q tests

# The whole suite under load: two busy loops, started and stopped by PID; the trap stops them however
# pytest ends. No test is left out: none decides a result by wall time (waits have generous bounds).
test-stress: install
	@( while :; do :; done ) & hog1=$$!; ( while :; do :; done ) & hog2=$$!; \
	trap 'kill $$hog1 $$hog2 2>/dev/null' EXIT; trap 'exit 130' INT TERM; \
	echo "busy loops: PIDs $$hog1 $$hog2"; \
	$(VPY) -m pytest -q tests

demo: install
	mkdir -p build/demo
	$(VENV)/bin/tsr-sil --scenario chapter --deviation --bag build/demo/chapter_closed_loop.mcap
	$(VENV)/bin/tsr-report build/demo/chapter_closed_loop.mcap --out build/demo/report > /dev/null
	@echo "figures (Figs. 5.3-5.6) and summary.json in build/demo/report/"

bench: install
	$(VPY) bench/run.py

clean:
	rm -rf $(VENV) build
