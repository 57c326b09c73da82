# Thin wrapper over CMake. `make demo` and `make test` do all set-up (scripts/install-deps).
JOBS ?= $(shell nproc)
BUILD_TYPE ?= RelWithDebInfo

.PHONY: all deps build build-asan test test-release test-asan demo bench clean

all: build

deps:
	@scripts/install-deps

build: deps
	@cmake -S . -B build -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) >/dev/null
	@cmake --build build -j $(JOBS) -- --no-print-directory -s

build-asan: deps
	@cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDYNEM_SANITIZE=ON >/dev/null
	@cmake --build build-asan -j $(JOBS) -- --no-print-directory -s

test-release: build
	@echo "== tests (release tree: build/) =="
	@ctest --test-dir build --output-on-failure -j $(JOBS)

test-asan: build-asan
	@echo "== tests (ASan+UBSan tree: build-asan/) =="
	@ctest --test-dir build-asan --output-on-failure -j $(JOBS)

# Both trees must pass; ctest's summary line of the last tree ends the output.
test: test-release test-asan

demo: build
	@scripts/demo

bench: build
	@build/bin/dynem bench --json bench/results/latest.json

clean:
	rm -rf build build-asan out
