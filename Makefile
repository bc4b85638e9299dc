# Everything a fresh machine (Python 3.11, nothing else) needs: `make demo`, `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv demo test fuzz colcon tf2-overlay bags bench bench-live results robustness moving-starts loo simcheck clean numba-clean

$(STAMP): requirements.txt constraints.txt setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements.txt -c constraints.txt
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps -e .
	$(BIN)/python -m imu_velocity.warm_up
	touch $(STAMP)

venv: $(STAMP)

demo: venv
	$(BIN)/imu-velocity compare bags/case*/ --out out/demo
	@echo "report: out/demo/report.md"

# tf2_msgs has no wheel: its interface package (interfaces/tf2_msgs) is built against the venv's ROS
# wheels into an overlay (~15 s), which the tests put on the nodes' paths to exercise /tf over DDS.
TF2_OVERLAY := out/tf2_overlay
TF2_PREFIX = $(abspath $(TF2_OVERLAY))/install/tf2_msgs
TF2_STAMP := $(TF2_OVERLAY)/.built
TF2_ENV = PYTHONPATH=$$(ls -d $(TF2_PREFIX)/lib/python3*/site-packages)$${PYTHONPATH:+:$$PYTHONPATH} \
  LD_LIBRARY_PATH=$(TF2_PREFIX)/lib$${LD_LIBRARY_PATH:+:$$LD_LIBRARY_PATH} IMU_VELOCITY_REQUIRE_TF2=1

$(TF2_STAMP): $(STAMP) interfaces/tf2_msgs/package.xml interfaces/tf2_msgs/CMakeLists.txt interfaces/tf2_msgs/msg/TFMessage.msg
	rm -rf $(TF2_OVERLAY) && mkdir -p $(TF2_OVERLAY)
	cd $(TF2_OVERLAY) && VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(BIN)):$$PATH \
	  AMENT_PREFIX_PATH=$(abspath $(VENV)) CMAKE_PREFIX_PATH=$(abspath $(VENV)) \
	  $(abspath $(BIN))/colcon build --base-paths ../../interfaces \
	  --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE=$(abspath $(BIN))/python > build.log 2>&1 \
	  || { tail -30 build.log; exit 1; }
	touch $(TF2_STAMP)

tf2-overlay: $(TF2_STAMP)

test: venv tf2-overlay
	$(TF2_ENV) $(BIN)/python -m pytest -q test

# 10,000 hypothesis cases of each fuzz test (make test runs 25 of each)
fuzz: venv
	FUZZ_EXAMPLES=10000 $(BIN)/python -m pytest -q test/test_fuzz.py

colcon: venv
	rm -rf out/colcon && mkdir -p out/colcon
	cd out/colcon && ../../$(BIN)/colcon build --base-paths ../.. --packages-select imu_velocity

bags: venv
	$(BIN)/imu-velocity simulate --out bags --cases 1-17 --rate 100 --thesis-txt out/thesis_logger --readme --force

DATA := ../shared/data
# The README's results table: every bundled case, every real recording, then the table itself.
results: venv
	$(BIN)/imu-velocity compare bags/case*/ --out out/results/sim --no-figures
	$(BIN)/imu-velocity compare $(DATA)/rtklib_drive0708 $(DATA)/wid_trial02 $(DATA)/wid_trial03 \
	  $(DATA)/wid_trial04 $(DATA)/wid_trial07 $(DATA)/wid_trial06 $(DATA)/thesis_format/G0A0R1.txt \
	  --out out/results/car --config config/car.yaml --no-figures
	# neu_aaronpan_drive starts rolling at 0.71 m/s (its first truth sample)
	$(BIN)/imu-velocity compare $(DATA)/neu_aaronpan_drive --initial-speed 0.71 --out out/results/neu \
	  --config config/car.yaml --no-figures
	$(BIN)/imu-velocity compare $(DATA)/rl_jackal_test2 --out out/results/robot --config config/robot.yaml
	# KITTI starts at 13.17 m/s (its first truth sample); not IMU-only, kept out of the headline figures
	$(BIN)/imu-velocity compare $(DATA)/kitti_0001 --initial-speed 13.17 --out out/results/kitti
	$(BIN)/imu-velocity table out/results/car/summary.json out/results/neu/summary.json \
	  out/results/sim/summary.json out/results/robot/summary.json out/results/kitti/summary.json --readme README.md

# Issue 10's offline speed figures (so far: the thesis filter, compiled against filterpy)
bench: venv
	$(BIN)/python bench/offline.py --data $(DATA) --readme README.md

# The simulator beside the shared real drives (issue 13): the README's table and docs/simulator_vs_real.png.
simcheck: venv
	$(BIN)/python bench/simcheck.py --data $(DATA) --readme README.md

# Issue 13's bar at each of several seeds: the 16 cases simulated afresh (~4 min)
simseeds: venv
	$(BIN)/python bench/simseeds.py --readme README.md

bench-live: venv
	$(BIN)/python bench/live.py

clean:
	rm -rf out build install log *.egg-info

# Issue 9's suite: every shared car drive as recorded and under each class of change (~11 min on 2 cores)
robustness: venv
	$(BIN)/python bench/robustness.py --data $(DATA) --readme README.md

# every shared car drive as if switched on while driving, at eight points of the drive (~5 min)
moving-starts: venv
	$(BIN)/python bench/moving_starts.py --data $(DATA) --readme README.md

# Issue 9's leave-one-drive-out choice of one estimator setting: the suite once per candidate value
# (~7 min each on 2 cores; the other settings as configured), then the README's table of left-out
# against in-sample scores. `make loo` chooses the gyro bias random walk;
# `make loo LOO_PARAM=health.standstill_s LOO_VALUES="8 15 30"` another setting
comma := ,
LOO_PARAM ?= noise.gyro_bias_random_walk
LOO_VALUES ?= 1.5e-5 3e-5 6e-5
# LOO_MOVING_STARTS=1: each value also on the moving starts (bench/moving_starts.py), their rows scored with the suite's
loo: venv
	mkdir -p out/loo
	for v in $(LOO_VALUES); do \
	  $(BIN)/python bench/robustness.py --data $(DATA) --set $(LOO_PARAM)=$$v \
	    --json-rows out/loo/$(LOO_PARAM)__$$v.json > out/loo/$(LOO_PARAM)__$$v.log || exit 1; \
	  tail -1 out/loo/$(LOO_PARAM)__$$v.log; \
	  if [ -n "$(LOO_MOVING_STARTS)" ]; then \
	    $(BIN)/python bench/moving_starts.py --data $(DATA) --set $(LOO_PARAM)=$$v \
	      --json-rows out/loo/$(LOO_PARAM)__$$v.moving.json > out/loo/$(LOO_PARAM)__$$v.moving.log || exit 1; \
	    tail -1 out/loo/$(LOO_PARAM)__$$v.moving.log; fi; done
	$(BIN)/python bench/loo.py $(foreach v,$(LOO_VALUES),$(v)=out/loo/$(LOO_PARAM)__$(v).json$(if $(LOO_MOVING_STARTS),$(comma)out/loo/$(LOO_PARAM)__$(v).moving.json)) \
	  --method both --readme README.md --block $(LOO_PARAM)

# numba's cache follows each module's own source only: after editing a compiled module, drop it all
numba-clean:
	find imu_velocity -name '*.nbi' -delete -o -name '*.nbc' -delete
