/*
 * dynem/sh.h — real spherical harmonics (SH): basis, projection of a lat-long
 * environment map (EM) with incremental update, irradiance, deringing windows,
 * rotation, adaptive band count, engine-ready output. Pure maths: no context, no I/O.
 * Functions without an object are reentrant; a projector is used by one thread at a time.
 *
 * USE
 *   1. dynem_sh_projector_create(&(dynem_sh_projector_desc){.width = W, .height = H,
 *      .bands = 5, .incremental = 1}, &proj);   (exact by default; .level =
 *      DYNEM_SH_LEVEL_FAST for the cheaper coarse update, see "Coarse level")
 *   2. dynem_sh_projector_project(proj, &em, coeffs);   (the whole EM, once; em: a
 *      dynem_em_view, e.g. from dynem_acquirer_em)
 *   3. after each EM change: dynem_sh_projector_update(proj, &em, changed, n, coeffs)
 *      with the changed texel indices (dynem_acquirer_changed_texels, acquire.h);
 *   4. optionally dynem_sh_window(bands, coeffs, DYNEM_SH_WINDOW_AUTO, 0, NULL) (no
 *      negative irradiance), dynem_sh_bands_for_tolerance (how many bands are worth
 *      shading), dynem_sh_irradiance (shade a normal), dynem_sh_rotate (into an object's
 *      frame), dynem_sh_to_unity_l2 / dynem_sh_dominant_light (engine lights);
 *   5. dynem_sh_projector_destroy(proj).
 * How projection and update work, accuracy and speed: docs/SH.md.
 *
 * Convention (docs/ARCHITECTURE.md): real orthonormal SH, coefficient index
 * l(l+1)+m, polar axis = world +Y, azimuth φ = atan2(x, z), no Condon–Shortley phase:
 *   Y_0,0 = 1/(2√π),  Y_1,-1 = c·x,  Y_1,0 = c·y,  Y_1,1 = c·z,  c = √(3/(4π)).
 * A "band count" B covers l = 0 … B-1 and has B² coefficients; 1 ≤ B ≤ DYNEM_SH_MAX_BANDS.
 * Coefficients are `float coeffs[B*B][3]` (linear RGB), of *radiance* unless a function
 * says irradiance. Irradiance E(n) = ∫ L(ω) max(0, n·ω) dω (so constant radiance 1 gives
 * E = π; divide by π for the outgoing radiance of a white Lambertian surface).
 *
 * EM input: a dynem_em_view (dynem/dynem.h, shared with the acquisition stage) whose
 * width × height must equal the projector's; only colour and known are read. `colour`
 * (W*H*3 floats, linear, row-major, row 0 = top = +Y, texel (u, v) centred at
 * φ = 2π(u+½)/W, θ = π(v+½)/H) and `known` (W*H bytes, nonzero = the texel has data; NULL
 * = all known). dynem_sh_project_reference takes the same two arrays directly.
 * Texel weight = its exact solid angle (2π/W)(cos θ0 − cos θ1), basis at its centre.
 *
 * Missing data (paper §7.1): a texel is a *source* when it is known and its colour is
 * finite and non-negative in all three channels (a known texel with NaN/Inf/negative
 * colour is counted as `invalid` and treated as missing: it never enters any sum). A
 * non-source texel takes the colour of the nearest source in the 4-connected image grid
 * (distance |Δv| + min(|Δu|, W−|Δu|): columns wrap across the seam, rows do not wrap over
 * the poles) when that distance is ≤ fill_radius (default 50 px); ties go to the smallest
 * texel index v*W+u. Texels with no source within the radius are *skipped*: directions
 * the scan never saw. desc.unseen (dynem_sh_unseen) says what lights them; the default,
 * LATITUDE, gives each skipped texel the mean colour of the covered (source or filled)
 * texels of its own EM row — a room's radiance varies far more with elevation (floor,
 * walls, ceiling) than round the horizon — and a row with none the nearest covered row's.
 * ZERO leaves them black (the coefficients integrate over the covered part only). The
 * result is exactly the projection of the EM with every skipped texel painted in its
 * policy colour. `dynem_sh_stats.covered_solid_angle` reports the solid angle covered by
 * sources and fill (its share of 4π is the session snapshot's `coverage`), `unseen` the
 * policy applied. Measured trade-off (docs/SH.md, bench lighting.coverage_sweep): at 40 %
 * coverage LATITUDE's irradiance error is about a third of ZERO's; at full coverage
 * every policy is ZERO.
 *
 * LIMITS: EMs ≤ DYNEM_EM_MAX_SIDE per side and DYNEM_EM_MAX_TEXELS texels (dynem.h),
 * bands ≤ DYNEM_SH_MAX_BANDS, texel values ≤ DYNEM_SH_MAX_RADIANCE; above:
 * DYNEM_ERROR_INVALID_ARGUMENT (sizes, before any allocation) or DYNEM_ERROR_OVERFLOW
 * (values).
 */
#ifndef DYNEM_SH_H
#define DYNEM_SH_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

#define DYNEM_SH_MAX_BANDS 16
#define DYNEM_SH_MAX_COEFFS (DYNEM_SH_MAX_BANDS * DYNEM_SH_MAX_BANDS)

/* ---- basis --------------------------------------------------------------------- */

/* Evaluates all B² basis functions at the direction dir (any non-zero finite length,
 * 1e-300 or 1e300 included: it is scaled by its largest component, then normalised).
 * Stable recurrence on x, y, z: no trigonometry, no division by sin θ, exact at the
 * poles. out must hold bands*bands values. */
DYNEM_API dynem_status dynem_sh_eval_basis(int bands, const float dir[3], float* out);
DYNEM_API dynem_status dynem_sh_eval_basis_d(int bands, const double dir[3], double* out);

/* Evaluates the SH function with coefficients coeffs (B² RGB triples) at dir. */
DYNEM_API dynem_status dynem_sh_eval(int bands, const float (*coeffs)[3], const float dir[3], float out_rgb[3]);

/* ---- projection of a lat-long EM ---------------------------------------------- */

typedef struct dynem_sh_projector dynem_sh_projector;

/* What lights the directions no source covers (the skipped texels above): a partly seen
 * room must not go dark where the scan never looked. Chosen by measurement against full
 * ground truth on partly scanned rooms (docs/SH.md, bench lighting.coverage_sweep). The
 * means are over the covered texels, solid-angle weighted; with nothing covered every
 * policy gives zero. Hemispheres: rows with 2v + 1 ≤ H are the upper one; one never
 * seen takes the mean of everything seen. */
typedef enum dynem_sh_unseen {
    DYNEM_SH_UNSEEN_DEFAULT = 0,    /* the measured choice: LATITUDE (docs/SH.md) */
    DYNEM_SH_UNSEEN_ZERO,           /* black: coefficients integrate over the covered part only */
    DYNEM_SH_UNSEEN_SCALE,          /* the seen mean radiance everywhere unseen */
    DYNEM_SH_UNSEEN_HEMISPHERE,     /* the seen mean of the same hemisphere (upper / lower, +Y up) */
    DYNEM_SH_UNSEEN_LATITUDE        /* the seen mean of the same EM row; unseen rows take the
                                       nearest seen row's (the two rows' mean when a row
                                       above and one below are as near) */
} dynem_sh_unseen;

/* The policy's name for CLIs and files: "default", "zero", "scale", "hemisphere",
 * "latitude" (NULL when u is none of them); parse: the inverse (DYNEM_ERROR_INVALID_ARGUMENT
 * for another name, *out unchanged). */
DYNEM_API const char* dynem_sh_unseen_name(dynem_sh_unseen u);
DYNEM_API dynem_status dynem_sh_unseen_parse(const char* name, dynem_sh_unseen* out);

typedef struct dynem_sh_projector_desc {
    uint32_t struct_size;   /* 0 or sizeof(dynem_sh_projector_desc) */
    int width, height;      /* EM size, each in [1, 65536], width*height ≤ 2^28 */
    int bands;              /* 1 … DYNEM_SH_MAX_BANDS; 0 = 5 */
    int fill_radius;        /* missing-texel fill radius in px, at most 254 (the fill map
                               stores distances in a byte; larger: INVALID_ARGUMENT);
                               0 = 50; < 0 = no fill */
    int incremental;        /* nonzero: keep state so dynem_sh_projector_update() works (at
                               level 1 about 4–5 bytes per texel at 5 bands: the fill map,
                               with the fill sources as 2-byte offsets when fill_radius ≤ 127
                               (4-byte indices above), and each 128-texel segment's
                               contribution ((2B−1)·3 floats: 2.9 bytes per texel at 16 bands);
                               plus the update's queues, in use as far as its largest
                               change; at a coarse level see below); zero:
                               dynem_sh_projector_project only (fastest, ~1 byte/texel
                               until a hole needs the fill, then ~6) */
    int resync_interval;    /* incremental: exact re-projection every N updates; 0 = 1000 */
    double resync_drift;    /* incremental: re-project when the rounding-drift bound,
                               relative to the largest coefficient, exceeds this; 0 = 1e-9 */
    int level;              /* resolution the projection runs at (see "Coarse level" below):
                               1 = the EM itself (exact: the reference); 2^k = cells of
                               2^k × 2^k texels. The factor used is the largest power of two
                               ≤ min(level, 16) that divides both W and H and, with a fill,
                               keeps 2(2^k − 1) ≤ fill_radius (1 if there is none: exact);
                               0 = DYNEM_SH_LEVEL_DEFAULT (1: exact); < 0 or > 4096: INVALID_ARGUMENT */
    int update_budget;      /* coarse level: at most this many cells are rebuilt per update(),
                               oldest changes first; the others stay pending for the next
                               updates (the lighting lags on frames that change more: see
                               docs/SH.md before using it). 0 = all (the result is then the
                               coarse projection of the current EM); < 0: INVALID_ARGUMENT.
                               Ignored at level 1 */
    dynem_sh_unseen unseen; /* what lights the skipped (unseen) directions; 0 = default */
} dynem_sh_projector_desc;

/* Coarse level (desc.level = 2^k > 1, e.g. DYNEM_SH_LEVEL_FAST; opt-in). Cell
 * (cu, cv) covers the texels [cu·2^k, (cu+1)·2^k) × [cv·2^k, (cv+1)·2^k); the cells are
 * projected as a (W/2^k) × (H/2^k) EM (a cell's solid angle is exactly the sum of its
 * texels'; the basis is taken at its centre). What each cell contributes:
 *  - coverage is exact, at full resolution: a texel is covered when it is a source or
 *    within fill_radius of one (the metric above), exactly as in the exact path;
 *  - a cell with a source (all its texels are covered, as 2(2^k − 1) ≤ fill_radius):
 *    radiance = the solid-angle-weighted mean over its texels of the sources' colours and,
 *    for its other texels, its fill colour = the weighted mean of its edge sources
 *    (sources with a 4-neighbour that is not a source; of all its sources if none is);
 *  - a cell without a source: its covered fraction (by solid angle) times the fill colour
 *    of the nearest cell with a source (cell grid, same metric, ties to the smallest
 *    index), which is always within (fill_radius + 2^(k+1) − 2) / 2^k cells;
 *  - no fill (fill_radius < 0): a cell's radiance is the sum of its sources' solid angle ×
 *    colour over the cell's solid angle.
 * So only the colour given to filled texels differs from the exact path (cell-level
 * instead of each texel's nearest source). The unseen policy runs on the cells, a cell's
 * uncovered fraction counting as unseen (its means: the cells' weighted colours). update() rebuilds the cells of the changed
 * texels and of the texels the coverage reaches anew, and hands the cells whose value
 * changed to an exact incremental projector of the cell grid; its cost follows the number
 * of changed cells, and the fill repair is 4^k times smaller than the exact path's.
 * Rebuilding a cell reads its 4^k texels. State: one byte per texel (the coverage
 * distance map) and about 75 bytes per cell. Stats count cells (filled: cells without a
 * source but with coverage; invalid: 0 — an invalid texel is simply not a source);
 * covered_solid_angle is the exact path's. Speed and error against the exact path:
 * docs/SH.md, bench entries pipeline.sh_update.*. */
#define DYNEM_SH_LEVEL_DEFAULT 1
/* The coarse level with the best speed against error in the live pipeline (docs/SH.md,
 * bench pipeline.sh_update.*). Opt-in: its irradiance error against the exact path is
 * above the 0.1 % the lighting is held to on real frames, and the exact level 1 is now
 * about as fast (docs/SH.md). */
#define DYNEM_SH_LEVEL_FAST 4


typedef struct dynem_sh_stats {
    uint64_t sources;       /* texels used with their own colour */
    uint64_t filled;        /* non-source texels given a neighbour's colour */
    uint64_t skipped;       /* non-source texels with no source within the radius */
    uint64_t invalid;       /* known texels with NaN/Inf/negative colour (not sources) */
    double covered_solid_angle; /* sr that contributed (4π when nothing was skipped) */
    uint64_t updates_since_resync;
    uint64_t resyncs;       /* exact re-projections done by update() so far */
    uint64_t touched;       /* last update: texels re-evaluated (level 1: the dirty segments'
                               texels; coarse level: the inner projector's count) */
    dynem_sh_unseen unseen; /* the policy that lit the skipped texels (never DEFAULT) */
} dynem_sh_stats;

DYNEM_API dynem_status dynem_sh_projector_create(const dynem_sh_projector_desc* desc, dynem_sh_projector** out);
DYNEM_API void dynem_sh_projector_destroy(dynem_sh_projector* p);

/* Largest texel value whose coefficients are always finite floats: the float row sums
 * and the float result stay in range for any EM whose sources are ≤ this. Above it,
 * project/update may fail with DYNEM_ERROR_OVERFLOW (nothing written; an incremental
 * projector then needs a new project() call); they never return Inf or NaN. */
#define DYNEM_SH_MAX_RADIANCE 1e37

/* Full projection of the EM (see the contract above for the view). Separable: per-row
 * sums of colour × cos mφ / sin mφ (float within blocks of 128 texels, double across
 * blocks), then per-row normalised Legendre weights in double. With `incremental`, also
 * (re)initialises the state that update() continues from. Writes bands² RGB triples. */
DYNEM_API dynem_status dynem_sh_projector_project(dynem_sh_projector* p, const dynem_em_view* em,
                                                  float (*coeffs)[3]);

/* Incremental update (needs desc.incremental): the caller changed the texels listed in
 * `changed` (n indices v*W+u, duplicates allowed) in the view's colour/known — every other
 * texel must be unchanged since the last project/update call; a listed source is taken
 * to have a new colour. The result is the projection of the current EM, as project()
 * gives it (to float rounding: only the double additions of the segments' differences
 * round, and their bound triggers a re-projection, see resync_drift). Level 1: the fill map of the last
 * projection is repaired in place, exactly (the cells of removed sources are cleared and
 * re-grown, new sources relax their neighbourhood; when sources come or go by more than
 * an eighth of the EM, the whole map is recomputed instead), and the EM's rows are cut
 * into segments of 128 texels, each keeping its contribution: the segments holding a
 * changed texel or a texel whose fill source moved, and the segments whose box of fill
 * sources (rows × segments) covers a segment with a recoloured (listed) source, are
 * re-evaluated from the EM and their difference added in double. Cost
 * O(k + relabelled texels + 128 × dirty segments + H × segments per row), however the
 * changes are spread over the EM. Re-projects every resync_interval updates or when the rounding bound
 * exceeds resync_drift. At a coarse level the same runs on the cells ("Coarse level"
 * above), after the changed texels' cells are rebuilt; a texel that stops being a source
 * makes the update rebuild every cell (the coverage map cannot be lowered back in place;
 * rare in acquisition). */
DYNEM_API dynem_status dynem_sh_projector_update(dynem_sh_projector* p, const dynem_em_view* em,
                                                 const uint32_t* changed, size_t n, float (*coeffs)[3]);

/* Counters of the last project/update call (and cumulative resyncs). */
DYNEM_API dynem_status dynem_sh_projector_stats(const dynem_sh_projector* p, dynem_sh_stats* out);

/* Reference projection in double by direct per-texel basis evaluation (slow; for tests and
 * the bench's error figures). Same missing-texel rules, the default unseen policy (each
 * skipped texel painted with its colour); fill_radius as in the desc (0 = 50, < 0 =
 * none). coeffs: bands² RGB triples of double. stats may be NULL. */
DYNEM_API dynem_status dynem_sh_project_reference(int width, int height, int bands, int fill_radius, const float* rgb,
                                                  const uint8_t* known, double (*coeffs)[3], dynem_sh_stats* stats);

/* ---- irradiance ----------------------------------------------------------------- */

/* Â_l: the clamped-cosine kernel's SH coefficient (× √(4π/(2l+1))), any l ≥ 0:
 * π, 2π/3, π/4, 0, −π/24, 0, π/64, … (closed form; NaN for l < 0). */
DYNEM_API double dynem_sh_cosine_lobe(int l);

/* Radiance coefficients → irradiance coefficients (in may equal out). */
DYNEM_API dynem_status dynem_sh_to_irradiance(int bands, const float (*radiance)[3], float (*irradiance)[3]);

/* Irradiance at a unit-or-not normal from *radiance* coefficients. */
DYNEM_API dynem_status dynem_sh_irradiance(int bands, const float (*radiance)[3], const float normal[3],
                                           float out_rgb[3]);
/* Batch: n normals (n×3 floats) → n RGB irradiances. Normals that are zero or not
 * finite give an error before anything is written. */
DYNEM_API dynem_status dynem_sh_irradiance_batch(int bands, const float (*radiance)[3], size_t n,
                                                 const float* normals, float* out_rgb);

/* ---- deringing windows ---------------------------------------------------------- */

typedef enum dynem_sh_window_kind {
    DYNEM_SH_WINDOW_NONE = 0,
    DYNEM_SH_WINDOW_LANCZOS, /* σ_l = sinc(π l / width)         (l < width, else 0) */
    DYNEM_SH_WINDOW_HANN,    /* w_l = ½ (1 + cos(π l / width))  (l < width, else 0) */
    DYNEM_SH_WINDOW_AUTO     /* the mildest window of the Lanczos family below whose
                                irradiance is ≥ 0 over the whole sphere; none if already.
                                Family by strength s: s ≤ 1 → σ at width bands/s; s > 1 →
                                σ^s at width bands (every weight falls monotonically with
                                s, no band is cut abruptly; s → ∞ leaves only l = 0).
                                Bisection on s, any band count. */
} dynem_sh_window_kind;

typedef struct dynem_sh_window_result {
    double width;            /* width used (INFINITY = no window) */
    double power;            /* exponent of the σ factors (1 except strong AUTO windows) */
    double strength;         /* AUTO: the strength s found (0 = no window needed) */
    double min_irradiance;   /* min over the sphere of the windowed irradiance, per the
                                channel that is lowest (after windowing) */
    double min_irradiance_before;
} dynem_sh_window_result;

/* Applies a window to radiance coefficients in place. width ≤ 0 = bands (LANCZOS/HANN;
 * ignored by NONE/AUTO). result may be NULL. */
DYNEM_API dynem_status dynem_sh_window(int bands, float (*coeffs)[3], dynem_sh_window_kind kind, double width,
                                       dynem_sh_window_result* result);
/* σ_l^power with σ_l = sinc(π l / width) (l < width, else 0), in place. */
DYNEM_API dynem_status dynem_sh_window_lanczos(int bands, float (*coeffs)[3], double width, double power);
/* Minimum over the sphere of the irradiance of radiance coefficients (all channels):
 * dense grid, then local refinement of the lowest cells. out_dir may be NULL. */
DYNEM_API dynem_status dynem_sh_min_irradiance(int bands, const float (*radiance)[3], double* out_min,
                                               float out_dir[3]);

/* ---- rotation -------------------------------------------------------------------- */

/* Rotates coefficient vectors by the world rotation rot (3×3 column-major float[9],
 * orthonormal with det +1 within 1e-4): out describes the environment L'(d) = L(rotᵀ d).
 * Ivanic–Ruedenberg recurrence (band 1 = rot itself in this basis). in may equal out.
 * For an object whose model matrix has rotation M and whose transfer vectors are in
 * object space, light it with the environment rotated by Mᵀ (world → object). */
DYNEM_API dynem_status dynem_sh_rotate(int bands, const float rot[9], const float (*in)[3], float (*out)[3]);
/* The block-diagonal SH rotation matrix: band l's (2l+1)×(2l+1) block, row-major, at
 * offset Σ_{k<l} (2k+1)² in out (Σ_{l<B} (2l+1)² doubles in all). */
DYNEM_API dynem_status dynem_sh_rotation_blocks(int bands, const float rot[9], double* out);

/* ---- adaptive band count --------------------------------------------------------- */

/* Smallest band count B ≤ bands whose irradiance truncation error bound is ≤ tolerance.
 * The bound is the relative RMS over the sphere: sqrt(Σ_{l≥B} Â_l² Σ_m c_lm²) /
 * sqrt(Σ_l Â_l² Σ_m c_lm²), from the given (higher-band) radiance coefficients, the
 * largest over the three channels; bands beyond the given ones are neglected (Â_l
 * decays like l^-2.5). out_bound (may be NULL) gets the bound for the chosen B. */
DYNEM_API dynem_status dynem_sh_bands_for_tolerance(int bands, const float (*radiance)[3], double tolerance,
                                                    int* out_bands, double* out_bound);

/* ---- engine-independent output ------------------------------------------------------ */

/* Unity's SphericalHarmonicsL2 layout sh[channel][9] in Unity's frame (left-handed, +Y up:
 * x_unity = x, y_unity = y, z_unity = −z of the dynem world), in the convention Unity's
 * shader packing assumes (unity_SHAr = (sh[3], sh[1], sh[2], sh[0] − sh[6]),
 * unity_SHBr = (sh[4], sh[5], 3·sh[6], sh[7]), unity_SHC = sh[8]), i.e.
 *   E(n)/π = sh0 + sh1·y + sh2·z + sh3·x + sh4·xy + sh5·yz + sh6·(3z²−1) + sh7·xz + sh8·(x²−y²)
 * is the irradiance over π (ShadeSH9's value) of the first 3 bands of `radiance`
 * (bands ≥ 1; missing bands count as zero). shader (may be NULL): the 7 float4 shader
 * constants unity_SHAr, SHAg, SHAb, SHBr, SHBg, SHBb, SHC. */
DYNEM_API dynem_status dynem_sh_to_unity_l2(int bands, const float (*radiance)[3], float sh[3][9],
                                            float shader[7][4]);

/* Dominant directional light from band 1 (bands ≥ 2): direction = normalised luminance-
 * weighted band-1 vector (c_1,-1, c_1,0, c_1,1) (world frame; points *towards* the light),
 * colour = the intensity C (per channel, irradiance at normal incidence) of the single
 * directional light whose band-1 projection best matches: C = (c_1 · d) / √(3/(4π)).
 * DYNEM_ERROR_NO_DATA if band 1 is zero. */
DYNEM_API dynem_status dynem_sh_dominant_light(int bands, const float (*radiance)[3], float dir[3], float rgb[3]);

#ifdef __cplusplus
}
#endif

#endif
