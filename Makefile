# Thin wrapper over CMake. `make demo` and `make test` work on a fresh Debian
# machine: they install the missing Debian packages first (apt-get, as root or
# through sudo).
BUILD ?= build
JOBS ?= $(shell nproc 2>/dev/null || echo 2)
DEBS := build-essential cmake pkg-config libode-dev libeigen3-dev nlohmann-json3-dev \
        libgtest-dev libgmock-dev libbenchmark-dev libcli11-dev gnuplot-nox python3-matplotlib
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: deps configure build test demo bench clean install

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
