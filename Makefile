# Developer entry points. `make setup` is idempotent: each step leaves a stamp in .venv/.stamps and
# reruns only when the files it was made from change (a no-op run takes well under a second).
#   make setup            venv + pinned requirements + demo_planner_msgs + editable install
#   make test             setup, then pytest (PYTEST_ARGS="-k foo" to narrow)
#   make lint             ruff over the package, tests and tools (rules in pyproject.toml)
#   make demo             setup, then `demo-planner demo`
#   make bench-collision  setup, then `demo-planner bench-collision`
#   make bench-overhead   setup, then `demo-planner bench-overhead` (costs outside the planner's search)
#   make bench-gtamp      setup, then the thesis's protocol on the real recordings (resumable), report

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := setup
.DELETE_ON_ERROR:

ROOT := $(CURDIR)
VENV := $(ROOT)/.venv
PY := $(VENV)/bin/python
STAMPS := $(VENV)/.stamps
MSG_BUILD := $(ROOT)/build/msg_schemas
# The interpreter the venv is made from (3.11: the ROS wheels are cp311).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
PYTEST_ARGS ?=

# Every ROS process of this project stays on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

REQUIREMENTS := requirements/base.txt requirements/hpp.txt requirements/lock.txt
INTERFACES := msg_schemas/CMakeLists.txt msg_schemas/package.xml \
	$(wildcard msg_schemas/msg/*.msg) $(wildcard msg_schemas/srv/*.srv) \
	$(wildcard msg_schemas/action/*.action)

# The ROS wheels install a ROS prefix (share/, lib/, include/) into the venv itself.
ROS_ENV := PATH="$(VENV)/bin:$$PATH" CMAKE_PREFIX_PATH="$(VENV)" AMENT_PREFIX_PATH="$(VENV)"

.PHONY: setup test lint ros2cli demo bench-collision bench-overhead bench-gtamp msgs clean-build

setup: $(STAMPS)/requirements $(STAMPS)/msgs $(STAMPS)/editable

# An existing venv is kept as it is (others may be using it); delete .venv to start over.
$(PY):
	bash tools/ensure_system_deps.sh "$(PYTHON)"
	"$(PYTHON)" -c 'import sys; assert sys.version_info[:2] == (3, 11), sys.version' \
		|| { echo "error: $(PYTHON) is not Python 3.11 (set PYTHON=...)" >&2; exit 1; }
	"$(PYTHON)" -m venv "$(VENV)"

# pip's own progress shows: the first install takes a few minutes.
$(STAMPS)/requirements: $(REQUIREMENTS) | $(PY)
	@echo "setup: installing the pinned wheels into .venv (first time: 2-5 minutes)"
	"$(PY)" -m pip install --disable-pip-version-check --progress-bar on \
		-r requirements/base.txt -r requirements/hpp.txt -c requirements/lock.txt
	mkdir -p "$(STAMPS)" && touch "$@"

# demo_planner_msgs: rosidl C/C++ typesupport libraries go to <venv>/lib (on the LD_LIBRARY_PATH the
# ROS wheels' bootstrap sets), the Python package to <venv>/lib/python3.11/site-packages.
$(STAMPS)/msgs: $(INTERFACES) $(STAMPS)/requirements
	bash tools/ensure_system_deps.sh "$(PYTHON)"
	mkdir -p "$(MSG_BUILD)"
	@echo "setup: building the demo_planner_msgs interfaces (CMake + rosidl, about a minute; logs in $(MSG_BUILD))"
	$(ROS_ENV) cmake -S msg_schemas -B "$(MSG_BUILD)" -DCMAKE_INSTALL_PREFIX="$(VENV)" \
		-DPython3_EXECUTABLE="$(PY)" -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release \
		> "$(MSG_BUILD)/configure.log" 2>&1 || { cat "$(MSG_BUILD)/configure.log"; exit 1; }
	$(ROS_ENV) cmake --build "$(MSG_BUILD)" -j 2 > "$(MSG_BUILD)/build.log" 2>&1 \
		|| { tail -n 60 "$(MSG_BUILD)/build.log"; exit 1; }
	$(ROS_ENV) cmake --install "$(MSG_BUILD)" > "$(MSG_BUILD)/install.log" 2>&1 \
		|| { cat "$(MSG_BUILD)/install.log"; exit 1; }
	env -u LD_LIBRARY_PATH -u _ROS_WHEELS_BOOTSTRAP_COMPLETE "$(PY)" -c \
		'import demo_planner_msgs.msg, demo_planner_msgs.srv, demo_planner_msgs.action; from rclpy.type_support import check_for_type_support as c; c(demo_planner_msgs.srv.PlanFromDemonstration); c(demo_planner_msgs.action.PlanDemonstration)'
	mkdir -p "$(STAMPS)" && touch "$@"

msgs: $(STAMPS)/msgs

# pip's editable install skips setup.py's data_files, so register the package in the venv's ament
# index by hand, with symlinks to the work tree (as `colcon build --symlink-install` would): with
# AMENT_PREFIX_PATH=<venv>, get_package_share_directory('demo_planner_ros') finds config/ and bags/.
SHARE := $(VENV)/share/demo_planner_ros
$(STAMPS)/editable: setup.py setup.cfg pyproject.toml package.xml resource/demo_planner_ros Makefile $(STAMPS)/requirements
	"$(PY)" -m pip install --disable-pip-version-check -q --no-deps -e .
	mkdir -p "$(SHARE)" "$(VENV)/share/ament_index/resource_index/packages"
	cp resource/demo_planner_ros "$(VENV)/share/ament_index/resource_index/packages/"
	ln -sfn "$(ROOT)/package.xml" "$(SHARE)/package.xml"
	ln -sfn "$(ROOT)/config" "$(SHARE)/config"
	ln -sfn "$(ROOT)/bags" "$(SHARE)/bags"
	mkdir -p "$(STAMPS)" && touch "$@"

# The real `ros2` CLI for test/ros/test_ros2_cli.py, installed from ../shared/ros2cli (ros2cli's jazzy
# sources) when that folder is there; it is a test tool, not a dependency of the package, and those
# tests skip, saying why, where it is absent.
ROS2CLI := $(abspath $(ROOT)/../shared/ros2cli)
ros2cli: $(STAMPS)/requirements
	if [ -f "$(ROS2CLI)/install.sh" ] && [ ! -x "$(VENV)/bin/ros2" ]; then bash "$(ROS2CLI)/install.sh" "$(VENV)"; fi

# pytest's exit code 5 (no test collected) is a failure here, not a quiet success.
test: setup ros2cli
	rc=0; "$(PY)" -m pytest $(PYTEST_ARGS) || rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "error: pytest collected no tests" >&2; exit 1; fi; exit $$rc

# The linter needs only the pinned requirements, not the message build.
lint: $(STAMPS)/requirements
	"$(VENV)/bin/ruff" check demo_planner_ros test tools

demo: setup
	"$(VENV)/bin/demo-planner" demo

bench-collision: setup
	"$(VENV)/bin/demo-planner" bench-collision

bench-overhead: setup
	"$(VENV)/bin/demo-planner" bench-overhead

# The thesis's protocol on the five real recordings (resumable: a sweep stopped midway goes on where
# it was). GTAMP_WORKERS runs in parallel (2 cores here). docs/results/gtamp holds the complete sweep
# at the planner defaults of 2026-12-16, docs/results/gtamp_2026_12_20 the one of 2026-12-20; GTAMP_OUT
# holds today's (each cell from its newest sweep: nothing left to run there but the report).
GTAMP_OUT ?= docs/results/gtamp_2026_12_21
GTAMP_WORKERS ?= 2
bench-gtamp: setup
	"$(VENV)/bin/demo-planner" bench --out "$(GTAMP_OUT)" --resume --workers $(GTAMP_WORKERS) \
		--tasks gtamp_shelf_0,gtamp_shelf_1,gtamp_shelf_2,gtamp_tunnel_0 --robots panda,ur5,iiwa \
		--planners demo_guided,keypoint,hpp --poses 0-9 --seeds 1-10 \
		--planner-seeds keypoint=1-3 --planner-seeds hpp=1 --max-time 60
	cp "$(GTAMP_OUT)/sweep.json" "$(GTAMP_OUT)/sweep_fixed.json"   # the waiter step writes its own
	"$(VENV)/bin/demo-planner" bench --out "$(GTAMP_OUT)" --resume --workers $(GTAMP_WORKERS) \
		--tasks gtamp_waiter_0 --robots kmr_iiwa --planners demo_guided,keypoint --poses 0 --seeds 1-10 \
		--max-time 300
	"$(VENV)/bin/demo-planner" report "$(GTAMP_OUT)" --no-views   # pages of 1.5-5 MB a cell stay out of docs/

clean-build:
	rm -rf "$(ROOT)/build" "$(STAMPS)/msgs"
