# Thin wrapper over CMake. `make demo` and `make test` work on a fresh Debian
# machine: they install the missing Debian packages first (apt-get, as root or
# through sudo).
BUILD ?= build
JOBS ?= $(shell nproc 2>/dev/null || echo 2)
DEBS := build-essential cmake pkg-config libode-dev libeigen3-dev nlohmann-json3-dev \
        libgtest-dev libgmock-dev libbenchmark-dev libcli11-dev gnuplot-nox python3-matplotlib \
        clang libclang-rt-dev llvm
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: deps configure build test demo bench clean install sanitize fuzz

deps:
	@missing=""; for p in $(DEBS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then echo "installing:$$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; fi

configure: deps
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release

build: configure
	cmake --build $(BUILD) -j $(JOBS)

test: build
	ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)

demo: build
	$(BUILD)/experiments/griplab compare --out out/demo --jobs $(JOBS)
	$(BUILD)/experiments/griplab plot out/demo

bench: build
	@for b in $(BUILD)/bench/*_bench; do echo "== $$b"; $$b; done

install: build
	cmake --install $(BUILD)

clean:
	rm -rf $(BUILD)

# Sanitizer build (clang): AddressSanitizer + UndefinedBehaviorSanitizer on
# every object, plus libFuzzer's coverage so that the fuzz targets (fuzz/)
# build in the same tree. `sanitize` runs the test programs SAN_TESTS under
# the sanitizers; `fuzz` runs each fuzz target for FUZZ_SECONDS. `make test`
# runs both (README: measured times).
SAN_BUILD ?= build-asan
# The parsing layers (common: JSON/CSV, tire: .tir) and experiments (every
# loader, the CLI and the bad-input cases through the sanitized binary). Left
# out: the plot tests (their time is spent in gnuplot), the noise
# identification searches (hundreds of filter passes, 4 min under ASan) and
# the closed-loop physics runs (estimator, friction, ABS, split lane, ESC/TCS,
# sensor faults: about
# 2 min under ASan; they exercise the same step code as the Release runs),
# and the characterisation targets' runs with their fits (about 110 s under
# ASan; the extraction's own tests stay in).
SAN_TESTS ?= griplab_common_tests griplab_tire_tests griplab_experiments_tests
SAN_EXCLUDE ?= _NOT_BUILT$$|^PlotCommand\.|^EstimateCommand\.IdentifiesSensorNoise|^EstimatorClosedLoop\.|^FrictionClosedLoop\.|^SensorFaultClosedLoop\.|^BaselineAbsPlant\.|^PeakAwareAbsClosedLoop\.|^SplitFrictionLane\.|^EscTcsClosedLoop\.|^CharacteriseLateral\.FrontAxle|^SlipSweepManeuver\.UpDownEstimates
SAN_FLAGS := -O1 -gline-tables-only -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all -fsanitize=fuzzer-no-link
SAN_ENV := ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:strict_string_checks=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
FUZZ_SECONDS ?= 20

sanitize: deps
	CC=clang CXX=clang++ cmake -S . -B $(SAN_BUILD) -DCMAKE_BUILD_TYPE=Sanitize -DGRIPLAB_BUILD_BENCH=OFF -DGRIPLAB_BUILD_FUZZ=ON \
	  -DCMAKE_CXX_FLAGS="$(SAN_FLAGS)" >/dev/null
	cmake --build $(SAN_BUILD) -j $(JOBS) --target griplab tir_fuzz json_fuzz log_fuzz $(SAN_TESTS)
	$(SAN_ENV) ctest --test-dir $(SAN_BUILD) --output-on-failure -j $(JOBS) -LE slurm -E '$(SAN_EXCLUDE)'

fuzz: sanitize
	$(SAN_ENV) fuzz/run_fuzzers.sh $(SAN_BUILD) $(FUZZ_SECONDS)

test: sanitize fuzz
