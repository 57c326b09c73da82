# Thin wrapper over CMake. `make demo` and `make test` do all set-up (scripts/install-deps).
JOBS ?= $(shell nproc)
BUILD_TYPE ?= RelWithDebInfo

.PHONY: all deps build build-asan build-tsan test test-release test-asan test-tsan demo bench clean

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

# ThreadSanitizer tree: only the tests whose subject is threads (the session's worker:
# pusher, worker and a reader polling the snapshot for 10,000 depth frames).
TSAN_TESTS = test_session
build-tsan: deps
	@cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDYNEM_TSAN=ON >/dev/null
	@cmake --build build-tsan -j $(JOBS) --target $(TSAN_TESTS) -- --no-print-directory -s

test-tsan: build-tsan
	@echo "== tests (ThreadSanitizer tree: build-tsan/, $(TSAN_TESTS)) =="
	@DYNEM_SESSION_FRAMES=10000 ctest --test-dir build-tsan --output-on-failure -j $(JOBS) -R '^($(TSAN_TESTS))$$'

# Every tree must pass; ctest's summary line of the last tree ends the output.
test: test-release test-asan test-tsan

demo: build
	@scripts/demo

bench: build
	@build/bin/dynem bench --json bench/results/latest.json

clean:
	rm -rf build build-asan build-tsan out
