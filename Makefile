# Thin wrapper over CMake. `make demo` and `make test` do all set-up (scripts/install-deps).
JOBS ?= $(shell nproc)
BUILD_TYPE ?= RelWithDebInfo

.PHONY: all deps build build-asan build-clang build-tsan build-runtime build-asan-fast test test-release test-asan test-asan-fast test-clang test-tsan test-runtime demo bench clean
.PHONY: build-fuzz fuzz
.PHONY: build-static test-static test-platform
.PHONY: deps-arm64 build-arm64 test-arm64 build-arm64-clang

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

# Sanitizer tree of the fast paths: ASan+UBSan with the hot loops' x86-64 clones kept
# (-DDYNEM_SANITIZE_FAST=ON; build-asan checks only their baseline code), the hot stages'
# tests only. On an AVX-512 CPU it checks the v4 clones (docs/PLATFORMS-vectorisation.md).
ASAN_FAST_TESTS = test_acquire test_holes test_sh_project test_sh_unseen test_sh_ops test_sh_coarse \
  test_sh_probes test_translate test_bake
build-asan-fast: deps
	@cmake -S . -B build-asan-fast -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDYNEM_SANITIZE=ON -DDYNEM_SANITIZE_FAST=ON >/dev/null
	@cmake --build build-asan-fast -j $(JOBS) --target $(ASAN_FAST_TESTS) -- --no-print-directory -s

test-asan-fast: build-asan-fast
	@echo "== tests (ASan+UBSan tree with the x86-64 clones: build-asan-fast/, the hot stages) =="
	@ctest --test-dir build-asan-fast --output-on-failure --no-tests=error -j $(JOBS) \
	  -R '^($(subst $(space),|,$(strip $(ASAN_FAST_TESTS))))$$'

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

# Static tree: libdynem.a (-DBUILD_SHARED_LIBS=OFF), the runtime library only (no baker:
# the quicker build); tests/test_static_build.sh checks its public symbols against the
# headers and plugin/dynem.map, installs it and builds and runs the C examples against it.
build-static: deps
	@cmake -S . -B build-static -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBUILD_SHARED_LIBS=OFF -DDYNEM_WITH_BAKE=OFF >/dev/null
	@cmake --build build-static -j $(JOBS) --target dynem -- --no-print-directory -s

test-static: build-static
	@echo "== static library (build-static/, -DBUILD_SHARED_LIBS=OFF -DDYNEM_WITH_BAKE=OFF) =="
	@DYNEM_BUILD_DIR=$(CURDIR)/build-static DYNEM_SHARED_BUILD_DIR=$(CURDIR)/build DYNEM_SOURCE_DIR=$(CURDIR) \
	  bash tests/test_static_build.sh

# The platform logic of cmake/platform.cmake (Android, iOS, Linux; no NDK or Xcode here)
# and CMakePresets.json: configure-time checks only, seconds.
test-platform:
	@DYNEM_SOURCE_DIR=$(CURDIR) bash tests/test_platform.sh

# Every tree must pass; ctest's summary line of the last ctest tree precedes the runtime check.
test: test-release test-clang test-asan test-asan-fast test-tsan test-runtime test-static

# libFuzzer tree (clang-14, -DDYNEM_FUZZ=ON: libFuzzer + ASan + UBSan): `make fuzz` runs
# every target of tests/fuzz/ for FUZZ_SECONDS each (FUZZ_TARGETS="image gltf" for some),
# fails on any finding and writes build-fuzz/fuzz-report.md (tests/fuzz/run_fuzz.sh).
FUZZ_SECONDS ?= 60
FUZZ_TARGETS ?=
build-fuzz: deps
	@CC=clang-14 CXX=clang++-14 cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDYNEM_FUZZ=ON >/dev/null
	@cmake --build build-fuzz -j $(JOBS) --target fuzz_targets -- --no-print-directory -s

fuzz: build-fuzz
	@FUZZ_SECONDS=$(FUZZ_SECONDS) tests/fuzz/run_fuzz.sh build-fuzz $(FUZZ_TARGETS)

# aarch64 cross build (docs/ARM64.md): Debian's GNU cross compiler against the arm64
# multiarch packages (scripts/install-deps --arm64), the suite under qemu-aarch64, and
# test_cross_arch against the x86-64 release tree's results (build/cross_arch.txt, written
# first). Under qemu the suite runs ~100× slower than natively: by default the runtime
# tests (acquisition, SH, session, EM/image/glTF readers and their fuzz replays);
# `make test-arm64 ARM64_CTEST_ARGS=` runs everything (docs/ARM64.md: what fails and why).
ARM64_TOOLCHAIN = cmake/toolchains/aarch64-linux-gnu
ARM64_TESTS ?= test_cross_arch|test_api_misuse|test_acquire|test_acquire_replay|test_exports|test_sh_cli|test_holes|test_em_state|test_frame_io|test_image_io|test_byte_order|test_core|test_sh_basis|test_sh_ops|test_sh_unseen|test_sh_coarse|test_sh_project|test_session|test_translate|fuzz_replay_.*
ARM64_CTEST_ARGS ?= -R '^($(ARM64_TESTS))$$'
deps-arm64:
	@scripts/install-deps --arm64

build-arm64: deps-arm64
	@cmake -S . -B build-arm64 -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_TOOLCHAIN_FILE=$(ARM64_TOOLCHAIN)-gcc.cmake \
	  -DCMAKE_EXPORT_COMPILE_COMMANDS=ON >/dev/null
	@cmake --build build-arm64 -j $(JOBS) -- --no-print-directory -s

test-arm64: build build-arm64
	@echo "== x86-64 reference for test_cross_arch (build/cross_arch.txt) =="
	@DYNEM_BUILD_DIR=$(CURDIR)/build DYNEM_CROSS_ARCH_REF= build/bin/test_cross_arch; test $$? -eq 77
	@echo "== tests under qemu-aarch64 (aarch64 GCC tree: build-arm64/) =="
	@ctest --test-dir build-arm64 --output-on-failure --no-tests=error -j $(JOBS) $(ARM64_CTEST_ARGS)

# The same cross build with clang-14 --target=aarch64-linux-gnu (built, not run).
build-arm64-clang: deps-arm64
	@cmake -S . -B build-arm64-clang -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_TOOLCHAIN_FILE=$(ARM64_TOOLCHAIN)-clang.cmake \
	  -DCMAKE_EXPORT_COMPILE_COMMANDS=ON >/dev/null
	@cmake --build build-arm64-clang -j $(JOBS) -- --no-print-directory -s

demo: build
	@scripts/demo

bench: build
	@build/bin/dynem bench --json bench/results/latest.json

clean:
	rm -rf build build-asan build-asan-fast build-tsan build-runtime build-fuzz out
	rm -rf build-arm64 build-arm64-clang build-arm64-sysroot
