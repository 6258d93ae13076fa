# Everything runs in a local venv (.venv) built from PyPI: ROS 2 Jazzy's rclpy and common_interfaces
# wheels included, so no ROS install is needed. `make test` and `make demo` work on a fresh machine.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
# The ROS wheels do not set AMENT_PREFIX_PATH; ament_index_python needs it to find message packages.
RUN    := PATH=$(abspath $(BIN)):$$PATH AMENT_PREFIX_PATH=$(abspath $(VENV)) $(BIN)/
PYTEST_ARGS ?=

.PHONY: all venv install test test-all lint demo bench accuracy library report bags clean

all: test

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# Dependencies once (they change only with setup.py); the package itself at every call, so the
# installed copy under test is always the working tree's.
$(VENV)/.deps: setup.py | $(BIN)/python
	$(BIN)/python -m pip install -q '.[ros,test]'
	touch $@

install: $(VENV)/.deps
	$(BIN)/python -m pip install -q --no-deps --force-reinstall .

venv: install

# ruff reads ruff.toml, mypy reads mypy.ini; the layer rules and the error-class rule are AST tests.
LINT_TESTS := test/test_layers.py test/test_errors.py

# DUALSLIP_FAIL_ON_SKIP: every test dependency is installed here, so a skipped test is a failure
# (test/conftest.py). Two tiers: `make test` leaves out the tests marked slow (evaluations over many walks,
# library builds, cluster runs, node processes: setup.cfg's markers); `make test-all` runs every test, as
# .ci/run does.
PYTEST := DUALSLIP_FAIL_ON_SKIP=1 $(RUN)pytest test -q -p no:cacheprovider

test: lint
	$(PYTEST) -m "not slow" $(PYTEST_ARGS)

test-all: lint
	$(PYTEST) $(PYTEST_ARGS)

lint: install
	$(RUN)ruff check dualslip_ros test launch setup.py
	$(RUN)ruff format --check dualslip_ros test launch setup.py
	$(RUN)mypy
	DUALSLIP_FAIL_ON_SKIP=1 $(RUN)pytest $(LINT_TESTS) -q -p no:cacheprovider

# The main job: the node on the embedded library, fed a shipped walk, estimates against truth.
demo: install
	$(RUN)demo

bench: install
	$(RUN)bench

# Accuracy on the evaluation set (walks no library gait made, doc/accuracy.md), four methods each:
# out/accuracy/accuracy.{csv,md} and a PNG per walk.
accuracy: install
	$(RUN)accuracy --output out/accuracy

# Rebuild the shipped default library with its gait family (the progress bar shows the time taken), then
# add the family's tangents (about 35 s); then the stiffness slices (doc/stiffness.md): the same model at
# k L/(m g) = 16, 20, 31, 36 (N/m for 80 kg and 1 m: k L/(m g) x 784.8), coarser grid, stored compact.
SLICE_STIFFNESS := 16:12556.8 20:15696 31:24328.8 36:28252.8
library: install
	$(RUN)build_library --speeds 1.0:1.6:0.05 --slopes -10:10:0.25 --jobs 2 \
		--output dualslip_ros/data/gait_library.npz
	$(RUN)python -m dualslip_ros.library.family_tangents dualslip_ros/data/gait_library.npz --jobs 2 --compact
	for pair in $(SLICE_STIFFNESS); do \
		file=dualslip_ros/data/stiffness/gait_library_k$${pair%%:*}.npz; \
		$(RUN)build_library --speeds 1.0:1.6:0.1 --slopes -10:10:0.5 --stiffness $${pair##*:} --jobs 2 \
			--output $$file && \
		$(RUN)python -m dualslip_ros.library.family_tangents $$file --jobs 2 --compact || exit 1; \
	done

report: install
	$(RUN)report --output out/report

clean:
	rm -rf $(VENV) build *.egg-info out

# Regenerate the shipped walks in bags/ (the exact commands are listed in bags/README.md).
SYNTH := $(RUN)synth_walk --grf-noise 0.02 --com-noise 0.02
bags: install
	$(SYNTH) --speed 1.3 --slope 0 --steps 20 --rate 200 --seed 1 --output bags/level_1.30mps.mcap
	$(SYNTH) --speed 1.1 --slope 6 --steps 16 --rate 200 --seed 2 --output bags/incline_6deg_1.10mps.mcap
	$(SYNTH) --speed 1.5 --slope -6 --steps 16 --rate 200 --seed 3 --output bags/decline_6deg_1.50mps.mcap
	$(SYNTH) --speed 1.27 --slope 3.6 --steps 16 --rate 500 --seed 4 --output bags/offgrid_3.6deg_1.27mps.mcap
	$(SYNTH) --scenario slope-step --speed 1.3 --slope 6 --steps 16 --rate 200 --seed 5 \
		--output bags/slope_step_0to6deg_1.30mps.mcap
	$(SYNTH) --scenario speed-ramp --speed 1.5 --slope 0 --steps 20 --rate 200 --seed 6 \
		--output bags/speed_ramp_1.1to1.5mps.mcap
	$(RUN)synth_walk --speed 1.2 --slope -3 --steps 16 --rate 1000 --grf-noise 0.04 --com-noise 0.04 \
		--drop 0.2 --com-drift 0.01,0.0 --seed 7 --output bags/noisy_dropouts_-3deg_1.20mps.mcap
