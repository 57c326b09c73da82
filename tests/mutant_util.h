/* mutant_util.h — what the mutation tests (test_*_mutants.c) share: a byte buffer, a
 * deterministic xorshift generator and reading a whole file. Include after cmocka.h. */
#ifndef DYNEM_TEST_MUTANT_UTIL_H
#define DYNEM_TEST_MUTANT_UTIL_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

typedef struct bytes {
    uint8_t* data;
    size_t size;
} bytes;

/* xorshift64: the same mutants on every run (the state is the seed). */
static inline uint32_t mutant_rng(uint64_t* state)
{
    *state ^= *state << 13, *state ^= *state >> 7, *state ^= *state << 17;
    return (uint32_t)(*state >> 16);
}

static inline bytes mutant_read_file(const char* path)
{
    FILE* f = fopen(path, "rb");
    assert_non_null(f);
    fseek(f, 0, SEEK_END);
    bytes b = {.size = (size_t)ftell(f)};
    fseek(f, 0, SEEK_SET);
    b.data = malloc(b.size);
    assert_non_null(b.data);
    assert_int_equal(fread(b.data, 1, b.size, f), b.size);
    fclose(f);
    return b;
}

#endif
