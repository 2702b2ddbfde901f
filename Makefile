# rotor_monitor: `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# DDS stays on this host (shared memory, no multicast on the network interface);
# see README "Multi-host test cells" for the setting on a real test cell.
export FASTDDS_BUILTIN_TRANSPORTS ?= SHM
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= SYSTEM_DEFAULT
export ROS_DOMAIN_ID ?= $(shell shuf -i 1-100 -n 1)
export TELEMETRY_ENABLED ?= false
export RERUN_TELEMETRY_ENABLED ?= false
export MPLBACKEND ?= Agg
export PYTHONDONTWRITEBYTECODE := 1

EXTRAS := ros,msgs,test,campaign,docs
# The typed topics: the rosidl interface package rotor_monitor_msgs, built with cmake +
# ninja from the PyPI wheels and installed into the venv (no sourcing needed after it).
MSGS := rotor_monitor_msgs
MSGS_BUILD := build/$(MSGS)
MSGS_SOURCES := $(MSGS)/CMakeLists.txt $(MSGS)/package.xml $(wildcard $(MSGS)/msg/*.msg)

.PHONY: venv msgs test test-fast demo bench lint lock fuzz docs clean

venv: $(STAMP)

# Every install takes the exact versions of constraints.txt, so what `make test` installs
# does not change from day to day.
$(STAMP): setup.py setup.cfg package.xml constraints.txt $(MSGS_SOURCES)
	@echo "== Setting up $(VENV) from constraints.txt (first run: 2-3 minutes)"
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --progress-bar off --upgrade pip
	$(BIN)/python -m pip install --progress-bar off -c constraints.txt -e '.[$(EXTRAS)]'
	$(MAKE) --no-print-directory msgs
	$(BIN)/python -c 'import rotor_model, rotor_monitor, rclpy, $(MSGS).msg' && touch $(STAMP)

# Build and install rotor_monitor_msgs into the venv (needs the venv's 'msgs' extra, which
# `make venv` installs; ninja rebuilds only what a changed .msg needs). The wheels' own
# environment is all it uses: no ROS install, no sourcing.
msgs:
	@echo "== Building $(MSGS) into $(VENV) (first build: 1-3 minutes)"
	test -f $(MSGS_BUILD)/CMakeCache.txt || \
	  AMENT_PREFIX_PATH=$(abspath $(VENV)) CMAKE_PREFIX_PATH=$(abspath $(VENV)) \
	  PATH=$(abspath $(BIN)):$$PATH $(BIN)/cmake -S $(MSGS) -B $(MSGS_BUILD) -G Ninja \
	  -DCMAKE_MAKE_PROGRAM=$(abspath $(BIN))/ninja -DPython3_EXECUTABLE=$(abspath $(BIN))/python \
	  -DCMAKE_INSTALL_PREFIX=$(abspath $(VENV)) -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release
	AMENT_PREFIX_PATH=$(abspath $(VENV)) PATH=$(abspath $(BIN)):$$PATH \
	  $(BIN)/cmake --build $(MSGS_BUILD)
	$(BIN)/cmake --install $(MSGS_BUILD) > $(MSGS_BUILD)/install.log

# Regenerate constraints.txt: a fresh venv resolves setup.py's version ranges, then freeze.
lock:
	rm -rf .lock-venv && $(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip
	.lock-venv/bin/python -m pip install --quiet '.[$(EXTRAS)]'
	{ echo "# Exact versions tested: make demo / make test / .ci/run install with -c constraints.txt."; \
	  echo "# Regenerate with 'make lock' (a fresh venv resolves setup.py's ranges, then pip freeze)."; \
	  .lock-venv/bin/python -m pip freeze | grep -iv '^rotor.monitor'; } > constraints.txt
	rm -rf .lock-venv

test: $(STAMP)
	$(BIN)/python -m pytest -q test

# Code style: ruff (pyflakes + pycodestyle, ruff.toml), then the ament linters (flake8 with
# the ROS 2 configuration and google import order, pep257).
lint: $(STAMP)
	$(BIN)/ruff check --no-cache .
	$(BIN)/python -m pytest -q -p no:cacheprovider -m linter test/test_lint.py

# The quick loop while editing: everything not marked slow (> ~5 s) or ros (rclpy/DDS).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider -n 2 -m "not slow and not ros" test

# The docs site (MkDocs Material, offline): references generated from the code; open site/index.html.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site

# The property-based suites with many more examples than the derandomized CI profile.
fuzz: $(STAMP)
	HYPOTHESIS_PROFILE=long $(BIN)/python -m pytest -q test -k fuzz

# The live demo: simulator -> virtual CAN -> ingest -> model + comparator nodes, Rerun .rrd,
# then the post-test replay of its saved bus traffic (demo_report/report.html);
# plus the example rig's Campbell diagram as a PNG.
demo: $(STAMP)
	$(BIN)/rotor-model campbell config/example_rig.yaml --plot campbell.png
	$(BIN)/rotor-monitor demo --config config/example_rig.yaml --rrd demo.rrd

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[bench]'
	for script in bench/*.py; do echo "== $$script"; $(BIN)/python $$script || exit 1; done

clean:
	rm -rf $(VENV) .lock-venv build *.egg-info demo_bag demo_report demo.rrd campbell.png site
