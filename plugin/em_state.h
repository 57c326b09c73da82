/* em_state.h — internal: acquirer state files that also record the world's up direction
 * (the session's desc.up, plugin/session.c). Attribute "dynemUp" (v3f, unit, the caller's
 * world); absent = +Y, as dynem_acquirer_save writes it (it knows nothing of up). The file
 * holds the EM in the gravity-aligned frame of that up, so it only fits a session with the
 * same up. */
#ifndef DYNEM_EM_STATE_H
#define DYNEM_EM_STATE_H

#include "dynem/acquire.h"

/* Two ups (unit) are the same within this, per component. */
#define DYNEM__STATE_UP_TOLERANCE 1e-6

/* dynem_acquirer_save with "dynemUp" = up (unit; NULL: the attribute is left out). */
dynem_status dynem__acquirer_save_up(const dynem_acquirer* acq, const char* path, const float up[3]);
/* dynem_acquirer_load, refusing (DYNEM_ERROR_INVALID_ARGUMENT, both ups in the message,
 * the acquirer unchanged) a file whose up differs from `up` (unit) by more than
 * DYNEM__STATE_UP_TOLERANCE. */
dynem_status dynem__acquirer_load_up(dynem_acquirer* acq, const char* path, const float up[3]);
/* The up a state file records (+Y when it records none); the header only is read. */
dynem_status dynem__state_file_up(dynem_context* ctx, const char* path, float up[3]);

#endif
