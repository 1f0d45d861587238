# Newcomer entry points: `make demo` and `make test` (both set up .venv when needed).
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.stamp-installed

# No DDS traffic leaves this machine; every rclpy process started from here inherits this.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
# Matplotlib without a display.
export MPLBACKEND := Agg

.PHONY: venv test demo bench example-bag clean

venv: $(STAMP)

$(STAMP): requirements.txt requirements-dev.txt setup.py
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -r requirements-dev.txt
	$(BIN)/python -m pip install -q --no-deps -e .
	@touch $@

test: venv
	$(BIN)/python -m pytest -q test

demo: venv
	$(BIN)/python -m stableinv_ros.demo

# Re-record the shipped example run (bags/ is otherwise never written by a target).
example-bag: venv
	$(BIN)/python -m stableinv_ros.pipeline --output bags/demo_run.mcap

bench: venv
	for b in benchmarks/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf build install log out plots .pytest_cache
