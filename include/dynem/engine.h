/*
 * dynem/engine.h — lighting and poses in the conventions engines and AR SDKs use, for
 * apps that shade with their own materials (Unity, ARCore, WebXR / three.js) or hand
 * dynem the poses their SDK gives. Pure maths: no context, no I/O, reentrant.
 *
 * Use:
 *   dynem_session_lighting l = {.struct_size = sizeof l};
 *   dynem_session_lighting_get(s, &l);            (l.engine is filled by the session)
 *   Unity:   RenderSettings.ambientProbe ← l.engine.unity_sh (or the 7 shader constants
 *            unity_shader); the main Light's transform.forward ← unity_light_forward, its
 *            final linear colour (URP _MainLightColor) ← main_light_colour;
 *   ARCore:  where the app read LightEstimate.getColorCorrection(): arcore_colour_correction;
 *            getEnvironmentalHdrAmbientSphericalHarmonics(): arcore_sh;
 *            getEnvironmentalHdrMainLightDirection(): main_light_direction;
 *            getEnvironmentalHdrMainLightIntensity(): π · main_light_colour;
 *   WebXR:   XRLightEstimate.sphericalHarmonicsCoefficients: webxr_sh; primaryLightDirection:
 *            main_light_direction; primaryLightIntensity: π · main_light_colour.
 * Or from any radiance coefficients: dynem_engine_lighting_from_sh(bands, sh, &corr, &out).
 * Where each convention comes from (Unity, ARCore, WebXR spec, three.js sources):
 * docs/ENGINES.md, "Lighting for engine materials".
 *
 * FRAMES
 * - dynem world: right-handed, +Y up (docs/ARCHITECTURE.md). When the host turns its SDK's
 *   poses into dynem poses with dynem_pose_from_opengl_camera (ARCore, ARKit, WebXR: their
 *   world is right-handed, +Y up), the dynem world IS the SDK's world: arcore_sh, webxr_sh
 *   and main_light_direction are in it.
 * - Unity world: left-handed, +Y up; a Unity point (x, y, z) is the dynem point (x, y, −z)
 *   (dynem_pose_from_unity_camera makes the dynem poses from Unity's). unity_sh,
 *   unity_shader and unity_light_forward are in Unity's world.
 *
 * NORMALISATION (E = irradiance, dynem/sh.h: constant radiance 1 gives E = π)
 * - Ambient: every SH output makes its engine's evaluator give E(n)/π (Unity's ShadeSH9,
 *   ARCore hello_ar's shader with its sphericalHarmonicFactors) or E(n) (three.js
 *   getIrradianceAt, which the material then multiplies by albedo/π): the diffuse ambient
 *   is albedo · E/π everywhere.
 * - Main light: Unity shades albedo · colour · max(n·l, 0) (no 1/π): main_light_colour is
 *   that colour. ARCore's hello_ar and three.js shade (albedo/π) · I · max(n·l, 0): their
 *   intensity I is π · main_light_colour (= dynem_sh_dominant_light's C).
 */
#ifndef DYNEM_ENGINE_H
#define DYNEM_ENGINE_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct dynem_engine_lighting {
    /* Unity SphericalHarmonicsL2, [channel][coefficient] as its indexer sh[c, i] reads:
     * Unity's convention (what RenderSettings.ambientProbe holds and its shader packing
     * assumes): sh[c][i] is the coefficient of P_i = (1, y, z, x, xy, yz, 3z²−1, xz, x²−y²)
     * in E(n)/π of the first 3 bands, n in Unity's world (dynem_sh_to_unity_l2). */
    float unity_sh[3][9];
    float unity_shader[7][4];        /* unity_SHAr, SHAg, SHAb, SHBr, SHBg, SHBb, SHC packed
                                        from unity_sh as Unity packs them: ShadeSH9(n) =
                                        SHA·(n, 1) + SHB·(xy, yz, z², zx) + SHC·(x² − y²)
                                        = E(n)/π (linear colour space) */
    /* Main (dominant) directional light from band 1 (dynem_sh_dominant_light). 0 when band 1
     * is zero or bands < 2: then the three fields below are zero. */
    int has_main_light;
    float main_light_direction[3];   /* dynem world, unit, from the surface towards the light
                                        (as ARCore's getEnvironmentalHdrMainLightDirection and
                                        WebXR's primaryLightDirection) */
    float unity_light_forward[3];    /* Unity world, unit: the Light's transform.forward (the
                                        way its light travels: −direction, z negated) */
    float main_light_colour[3];      /* linear RGB: the colour K of a directional light shaded
                                        albedo · K · max(n·l, 0) (Unity) whose band-1
                                        projection equals that of E/π along the direction
                                        (all of it for a single distant light):
                                        dynem_sh_dominant_light's C / π. ARCore / three.js
                                        intensity: π · K */
    /* ARCore AMBIENT_INTENSITY mode, LightEstimate.getColorCorrection(), in ARCore's
     * convention: [0..2] RGB scales with G = 1 in GAMMA space (ARCore: "reported in gamma
     * color space"; linear = value^2.2), [3] the mean pixel intensity in gamma space, [0, 1].
     * Computed from the mean radiance over the sphere (band 0) seen through the current
     * camera (the correction's inverse applied, when given): (r/g)^(1/2.2), 1, (b/g)^(1/2.2)
     * (a negative ratio gives 0), and the sRGB encoding of its luminance (Rec. 709 weights),
     * clamped to [0, 1]. hello_ar multiplies its gamma-encoded colour by
     * rgb · (intensity / 0.466). All zero when that mean is not positive in G. */
    float arcore_colour_correction[4];
    /* ARCore getEnvironmentalHdrAmbientSphericalHarmonics(): 9 coefficients × RGB,
     * coefficient-major (c0.r c0.g c0.b c1.r …), radiance, in ARCore's basis (the one its
     * hello_ar sample's sphericalHarmonicFactors assume: Y_i = s_i K_i P_i with the signs
     * s = (+ − + − + − + − +), the Condon–Shortley phase of a z-polar basis), dynem world:
     * the sample's shader, Σ a_i f_i P_i(n), gives E(n)/π of the first 3 bands. */
    float arcore_sh[27];
    /* WebXR XRLightEstimate.sphericalHarmonicsCoefficients: 27 floats in the same
     * coefficient-major layout, order C00, C1-1, C10, C11, C2-2 … C22 (the spec; it names no
     * sign convention nor radiance vs irradiance), radiance, in the basis three.js's
     * SphericalHarmonics3 uses (XREstimatedLight copies the array into its LightProbe):
     * Y_i = K_i P_i, no sign changes; dynem world: getIrradianceAt(n) gives E(n). */
    float webxr_sh[27];
} dynem_engine_lighting;

/* Fills out from `bands` radiance coefficients (dynem world, dynem/sh.h; 1 ≤ bands ≤
 * DYNEM_SH_MAX_BANDS; only the first 3 bands are used, missing ones count as zero).
 * correction: the current colour correction (its inverse tints the ambient colour as the
 * camera sees it) or NULL or all zero (= identity); it affects only
 * arcore_colour_correction. NULL radiance or out, bands out of range or a non-finite
 * coefficient among the first bands²: DYNEM_ERROR_INVALID_ARGUMENT, out untouched. */
DYNEM_API dynem_status dynem_engine_lighting_from_sh(int bands, const float (*radiance)[3],
                                                    const dynem_colour_correction* correction,
                                                    dynem_engine_lighting* out);

/* ---- poses ------------------------------------------------------------------------- */

/* An SDK camera pose (camera → world, column-major, rigid) with OpenGL camera axes (x
 * right, y up, looking down −z) in a right-handed world — ARCore Pose.toMatrix, ARKit
 * ARCamera.transform, WebXR XRView.transform.matrix — as a dynem pose (OpenCV camera
 * axes: x right, y down, z forward; same world): pose · diag(1, −1, −1, 1). */
DYNEM_API dynem_status dynem_pose_from_opengl_camera(const float pose[16], float out[16]);
/* A Unity camera's transform.localToWorldMatrix (Unity camera axes x right, y up, z
 * forward, in Unity's left-handed world) as a dynem pose: S · pose · diag(1, −1, 1, 1),
 * S = diag(1, 1, −1, 1) (Unity world → dynem world). */
DYNEM_API dynem_status dynem_pose_from_unity_camera(const float local_to_world[16], float out[16]);
/* Both: NULL or non-finite input, or a bottom row other than (0 0 0 1):
 * DYNEM_ERROR_INVALID_ARGUMENT, out untouched. out may alias the input. */

#ifdef __cplusplus
}
#endif

#endif
