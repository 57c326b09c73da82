# Thin wrapper over CMake. `make demo` and `make test` do all set-up (scripts/install-deps).
JOBS ?= $(shell nproc)
BUILD_TYPE ?= RelWithDebInfo

.PHONY: all deps build build-asan build-clang build-tsan build-runtime test test-release test-asan test-clang test-tsan test-runtime demo bench clean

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
	@ctest --test-dir build --output-on-failure --no-tests=error -j $(JOBS)

# clang tree (Debian's clang-14, the compiler family of the Android NDK and Xcode): the
# same release build and the whole suite, so neither compiler's build can rot unseen.
build-clang: deps
	@CC=clang-14 CXX=clang++-14 cmake -S . -B build-clang -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
	@cmake --build build-clang -j $(JOBS) -- --no-print-directory -s

test-clang: build-clang
	@echo "== tests (clang-14 release tree: build-clang/) =="
	@ctest --test-dir build-clang --output-on-failure --no-tests=error -j $(JOBS)

test-asan: build-asan
	@echo "== tests (ASan+UBSan tree: build-asan/) =="
	@ctest --test-dir build-asan --output-on-failure --no-tests=error -j $(JOBS)

# ThreadSanitizer tree: only the tests whose subject is threads (the session's worker:
# pusher, worker, a reader polling the snapshot and a render thread drawing, for 10,000
# depth frames; worker against synchronous mode on the 7-Scenes frames).
TSAN_TESTS = test_session test_session_scenes
space := $(subst ,, )
build-tsan: deps
	@cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDYNEM_TSAN=ON >/dev/null
	@cmake --build build-tsan -j $(JOBS) --target $(TSAN_TESTS) -- --no-print-directory -s

test-tsan: build-tsan
	@echo "== tests (ThreadSanitizer tree: build-tsan/, $(TSAN_TESTS)) =="
	@DYNEM_SESSION_FRAMES=10000 ctest --test-dir build-tsan --output-on-failure --no-tests=error -j $(JOBS) \
	  -R '^($(subst $(space),|,$(strip $(TSAN_TESTS))))$$'

# Runtime tree: the library an app ships (-DDYNEM_WITH_BAKE=OFF: no Embree, glTF writer,
# Draco encoder or libpng), only the library target; scripts/check-runtime-lib checks
# its links and that a host program gets DYNEM_ERROR_UNSUPPORTED from the bake ABI.
build-runtime: deps
	@cmake -S . -B build-runtime -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDYNEM_WITH_BAKE=OFF >/dev/null
	@cmake --build build-runtime -j $(JOBS) --target dynem -- --no-print-directory -s

test-runtime: build-runtime
	@echo "== runtime library (build-runtime/, -DDYNEM_WITH_BAKE=OFF) =="
	@scripts/check-runtime-lib build-runtime

# Every tree must pass; ctest's summary line of the last ctest tree precedes the runtime check.
test: test-release test-clang test-asan test-tsan test-runtime

demo: build
	@scripts/demo

bench: build
	@build/bin/dynem bench --json bench/results/latest.json

clean:
	rm -rf build build-asan build-tsan build-runtime out
