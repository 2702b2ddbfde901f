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

.PHONY: venv test demo bench lint clean

venv: $(STAMP)

$(STAMP): setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[ros,test]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q test

# The live demo: simulator -> virtual CAN -> ingest -> model + comparator nodes, Rerun .rrd,
# then the post-test replay of its saved bus traffic (demo_report/report.html);
# plus the example rig's Campbell diagram as a PNG.
demo: $(STAMP)
	$(BIN)/rotor-model campbell config/example_rig.yaml --plot campbell.png
	$(BIN)/rotor-monitor demo --config config/example_rig.yaml --rrd demo.rrd

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	for script in bench/*.py; do echo "== $$script"; $(BIN)/python $$script || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info demo_bag demo_report
