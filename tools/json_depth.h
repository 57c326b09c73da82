/* json_depth.h — a nesting bound checked before any JSON text reaches a recursive parser
 * (cJSON allows 1000 levels; tinygltf/nlohmann recurse without a bound), so hostile input
 * cannot exhaust the stack. */
#ifndef DYNEM_JSON_DEPTH_H
#define DYNEM_JSON_DEPTH_H

#include <stddef.h>

/* Nesting the tools accept in every JSON file they read (SH coefficients, sequence.json). */
#define DYNEM_TOOL_JSON_MAX_DEPTH 64

/* 1 when `text` (len bytes, need not be NUL-terminated) opens more than max_depth nested
 * arrays/objects at some point, 0 otherwise. Brackets inside strings (escapes included)
 * do not count. Linear time, no allocation; says nothing about whether the text is valid
 * JSON (the parser that runs afterwards does). */
int dynem_tool_json_depth_exceeds(const char* text, size_t len, int max_depth);

#endif
