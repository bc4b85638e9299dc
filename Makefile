# Everything a fresh machine (Python 3.11, nothing else) needs: `make demo`, `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv demo test colcon bags bench-live bench-estimator real clean

$(STAMP): requirements.txt constraints.txt setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements.txt -c constraints.txt
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps -e .
	touch $(STAMP)

venv: $(STAMP)

demo: venv
	$(BIN)/imu-velocity compare bags/case*/ --out out/demo
	@echo "report: out/demo/report.md"

test: venv
	$(BIN)/python -m pytest -q test

colcon: venv
	rm -rf out/colcon && mkdir -p out/colcon
	cd out/colcon && ../../$(BIN)/colcon build --base-paths ../.. --packages-select imu_velocity

bags: venv
	$(BIN)/imu-velocity simulate --out bags --cases 1-16 --rate 100 --seed 1 --readme --force

real: venv
	$(BIN)/imu-velocity compare ../shared/data/rtklib_drive0708 ../shared/data/wid_trial02 \
	  ../shared/data/wid_trial04 ../shared/data/wid_trial06 ../shared/data/rl_jackal_test2 \
	  ../shared/data/thesis_format/G0A0R1.txt --out out/real

bench-live: venv
	$(BIN)/python bench/live.py

bench-estimator: venv
	$(BIN)/python bench/estimator.py

clean:
	rm -rf out build install log *.egg-info
