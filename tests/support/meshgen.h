/* meshgen.h — procedural test meshes with known transfer (test support: tests, bench, CLI).
 *
 * Each generator returns a new asset (dynem_asset_from_arrays) or a status. Shapes:
 *   sphere   icosphere of radius 1 at (0, 1, 0), exact normals; convex, so its transfer
 *            is the projected clamped cosine everywhere.
 *   cavity   the inside of a unit icosphere at the origin with the cap above y = 0.5 cut
 *            away, normals inward. In a sphere the cosine-weighted view of any region is
 *            its share of the sphere's area, so every vertex sees the opening with the same
 *            fraction f, and with albedo ρ the bounce series is f Σ_k (ρ(1−f))^k.
 *            (Unreferenced vertices of the cap remain; their normals point inward.)
 *   triangle one triangle in y = 0, normal +Y.
 *   box      closed box [-1,1]×[0,2]×[-1,1] plus a small upward triangle on its floor
 *            (vertices 8…10): those see nothing but the box, T ≈ 0.
 *   disc     a disc of radius 1 at height h = 0.2 (normal -Y below, two-sided for rays)
 *            plus a thin vertical leg to y = 0 at its centre: the shadow plane's centre
 *            is blocked by the cosine-weighted fraction R²/(R²+h²).
 */
#ifndef DYNEM_MESHGEN_H
#define DYNEM_MESHGEN_H

#include "dynem/asset.h"

#define DYNEM_MESHGEN_DISC_HEIGHT 0.2f
#define DYNEM_MESHGEN_BOX_FLOOR_FIRST 8u /* first vertex of the floor triangle in the box */

dynem_status dynem__meshgen(dynem_context* ctx, const char* kind, int detail, dynem_asset** out);

/* The message of the calling thread's last failed dynem__meshgen ("" if none). meshgen
 * uses the public API only, so its own refusals (NULL argument, unknown kind, out of
 * memory) cannot set dynem_last_error(): they are here, and in ctx's logger
 * (DYNEM_LOG_ERROR); a failure of dynem_asset_from_arrays is in both places. */
const char* dynem__meshgen_last_error(void);

#endif
