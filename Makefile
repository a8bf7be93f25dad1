# twomr: the two commands of the README, plus bench and lint.
#   make demo   the main job (paper U-turn through the three ROS nodes, AISMC and ISMC,
#               recorded to bags, report from the bags)
#   make test   the test suite
# Both create .venv from PyPI on first use and are fast when it is up to date.

VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.twomr-installed

# DDS stays on this machine unless the caller says otherwise: every rclpy
# process started from here talks only over loopback, on its own domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 57

.PHONY: demo test test-fast bench bench-sim bench-mujoco bench-dds bench-montecarlo bench-lockstep bench-bags lint docs venv clean

venv: $(STAMP)

$(STAMP): setup.py setup.cfg package.xml requirements/base.txt requirements/dev.txt requirements/ros-jazzy-pypi.txt requirements/optional.txt requirements/bench.txt \
        requirements/ros-msg-build.txt requirements/build_tf2_msgs.sh requirements/tf2_msgs/msg/TFMessage.msg
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check "setuptools>=64" wheel \
	    -r requirements/ros-jazzy-pypi.txt -r requirements/base.txt -r requirements/dev.txt \
	    -r requirements/optional.txt -r requirements/bench.txt
	@# PyPI has no tf2_msgs wheel: build it into the venv unless it imports already
	bash requirements/build_tf2_msgs.sh $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@# setup.cfg puts executables in lib/twomr (where `ros2 run` looks); link them onto PATH.
	@for f in $(VENV)/lib/twomr/*; do ln -sf "../lib/twomr/$$(basename $$f)" $(VENV)/bin/; done
	@touch $@

demo: $(STAMP)
	$(VENV)/bin/twomr demo --params config/paper_uturn.yaml

# two pytest-xdist workers (the tests' DDS domains are per worker: test/ros_helpers.py);
# TEST_WORKERS=0 runs them in this one process
TEST_WORKERS ?= 2

test: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist worksteal

test-fast: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist worksteal -m "not slow"

bench: $(STAMP)
	$(PY) bench/run_all.py

bench-sim: $(STAMP)
	$(PY) bench/run_all.py --only sim

bench-mujoco: $(STAMP)
	$(PY) bench/run_all.py --only mujoco,sim_to_sim

bench-montecarlo: $(STAMP)
	$(PY) bench/run_all.py --only montecarlo

bench-lockstep: $(STAMP)
	$(PY) bench/run_all.py --only lockstep

bench-bags: $(STAMP)
	$(PY) bench/run_all.py --only bags

bench-dds: $(STAMP)
	$(PY) bench/run_all.py --only latency,realtime,recorder

lint: $(STAMP)
	$(PY) -m flake8 twomr_control twomr_sim test bench setup.py

clean:
	rm -rf build install log out .pytest_cache

docs: $(STAMP)
	$(PY) -m twomr_control.contracts.gen_docs
