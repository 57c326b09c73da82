/* fastpath.h — the one place that says how a hot loop asks for its machine code, on each
 * compiler (GCC, clang) and architecture (x86-64, aarch64, others). Not installed.
 *
 * A hot function is written as a plain loop (or with the vector extensions of vec8.h) that
 * both compilers vectorise, and is marked with one of:
 *   DYNEM__CLONES_V4    x86-64: AVX-512 (x86-64-v4), AVX2+FMA (x86-64-v3) and baseline
 *                       clones, one picked at load time by an ifunc resolver
 *   DYNEM__CLONES_V3    x86-64: x86-64-v3 and baseline clones (clang: as _V4)
 *   DYNEM__CLONES_AVX2  x86-64: AVX2 (no FMA: the same roundings as the baseline) and
 *                       baseline clones
 * followed by one of
 *   DYNEM__O3                  optimise at -O3
 *   DYNEM__O3_CONTRACT_FAST    -O3 and fused multiply-adds (in the FMA clones)
 *   DYNEM__O3_CONTRACT_OFF     -O3, no fused multiply-adds (bit-identical in every clone)
 * and a function marked _CONTRACT_FAST starts its body with DYNEM__CONTRACT_FAST_HERE:
 * clang has no per-function attribute for contraction, only a pragma at the start of a
 * compound statement, which covers that statement's own expressions (not those of the
 * inline helpers it calls: write the arithmetic in the loop). _CONTRACT_OFF needs no
 * pragma: under clang a file is never built -ffp-contract=fast where one of its
 * functions must not fuse (the backend then fuses regardless of pragmas).
 * DYNEM__VECTOR_LOOP = DYNEM__CLONES_V4 DYNEM__O3 (the acquisition's per-pixel loops).
 *
 * How each compiler gets there:
 * - GCC: target_clones and optimize("O3", "fp-contract=...") attributes.
 * - clang: target_clones with single features (below: its "arch=" clones are broken in
 *   clang 14); no optimize attribute, so cmake/library/fastpath.cmake compiles the files holding hot loops at
 *   -O3 (clang vectorises at -O2 too; -O3 matches GCC's unrolling and interleaving) and at
 *   -ffp-contract=off outside the pragmas (ISO C's contraction, as GCC in -std=c11 mode;
 *   clang's default "on" would fuse within expressions and round differently from GCC).
 * - aarch64 (and any other architecture): NEON (or the target's baseline) vectors, no
 *   clones; the same O3 and contraction as on x86-64. FMA is in aarch64's baseline, so
 *   code built -ffp-contract=fast (the acquisition's files) fuses there everywhere and
 *   rounds as x86-64's v3 clone does, not as its baseline.
 * - No clones when the build's own target has AVX2 or more (-march=native,
 *   -march=x86-64-v3): clones below it are of no use, and GCC 12 crashes (internal
 *   compiler error) on the triangle kernel's v3 clone under -march=native on an AVX-512
 *   machine.
 * - No clones under ASan or TSan (either compiler), unless the build defines
 *   DYNEM_SANITIZE_CLONES=1 (CMake option DYNEM_SANITIZE_FAST, make test-asan-fast): by
 *   default the sanitizer trees check the baseline code; the fast tree checks the clones
 *   this CPU picks (docs/PLATFORMS-vectorisation.md says which, and what stays unchecked).
 * - A cloned function's name must be unique in the library, static or not: clang 14 emits
 *   the resolver of a static cloned function f as a global symbol f.resolver, and the
 *   clang build's link fails ("multiple definition of `f.resolver'") on a second f.
 */
#ifndef DYNEM_FASTPATH_H
#define DYNEM_FASTPATH_H

/* sanitizer builds: GCC defines __SANITIZE_*__, clang only answers __has_feature */
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define DYNEM__SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define DYNEM__SANITIZED 1
#endif
#endif
#ifndef DYNEM__SANITIZED
#define DYNEM__SANITIZED 0
#endif
#ifndef DYNEM_SANITIZE_CLONES
#define DYNEM_SANITIZE_CLONES 0
#endif

#if defined(__GNUC__) && defined(__x86_64__) && !defined(__AVX2__) && (!DYNEM__SANITIZED || DYNEM_SANITIZE_CLONES)
#if defined(__clang__)
/* clang 14 takes one feature per clone (with the features LLVM implies: avx512vl brings
 * avx512f, avx2, fma, f16c), and its resolver tests "arch=x86-64-vN" with
 * __builtin_cpu_is, a CPU-model match: it never picks the v3 clone and picks the v4 one
 * on a CPU model it does not know, AVX-512 or not (checked: the resolver's code). So
 * clang gets feature clones; its AVX2 clone has no FMA (avx2 does not imply it). */
#define DYNEM__CLONES_V4 __attribute__((target_clones("avx512vl", "avx2", "default")))
#define DYNEM__CLONES_V3 __attribute__((target_clones("avx512vl", "avx2", "default")))
#else
#define DYNEM__CLONES_V4 __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#define DYNEM__CLONES_V3 __attribute__((target_clones("arch=x86-64-v3", "default")))
#endif
#define DYNEM__CLONES_AVX2 __attribute__((target_clones("avx2", "default")))
#else
#define DYNEM__CLONES_V4
#define DYNEM__CLONES_V3
#define DYNEM__CLONES_AVX2
#endif

#if defined(__GNUC__) && !defined(__clang__)
#define DYNEM__O3 __attribute__((optimize("O3")))
#define DYNEM__O3_CONTRACT_FAST __attribute__((optimize("O3", "fp-contract=fast")))
/* GCC 12 drops -fno-trapping-math for a function whose optimize attribute names
 * fp-contract, and then will not if-convert the selects: hence it is named again. */
#define DYNEM__O3_CONTRACT_OFF __attribute__((optimize("O3", "fp-contract=off", "no-trapping-math")))
#define DYNEM__CONTRACT_FAST_HERE
#elif defined(__clang__)
#define DYNEM__O3
#define DYNEM__O3_CONTRACT_FAST
#define DYNEM__O3_CONTRACT_OFF
#define DYNEM__CONTRACT_FAST_HERE _Pragma("clang fp contract(fast)")
#else
#define DYNEM__O3
#define DYNEM__O3_CONTRACT_FAST
#define DYNEM__O3_CONTRACT_OFF
#define DYNEM__CONTRACT_FAST_HERE
#endif

#define DYNEM__VECTOR_LOOP DYNEM__CLONES_V4 DYNEM__O3

#endif
