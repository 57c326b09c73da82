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
 *            final linear colour (URP _MainLightColor) ← main_light_colour (the ambient
 *            outputs exclude that light: draw both, see AMBIENT AND MAIN LIGHT);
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
 * AMBIENT AND MAIN LIGHT (c_i: the first 3 bands of the radiance coefficients, missing
 * bands zero; E = irradiance, dynem/sh.h: constant radiance 1 gives E = π)
 * An app draws the ambient SH AND the main light, so the ambient must not contain the
 * light again (ARCore defines its ambient SH as the light besides the main light). With
 * d, C the light of dynem_sh_dominant_light (d: the luminance-weighted band-1 direction,
 * C per channel: the irradiance at normal incidence of the directional light whose band-1
 * projection matches along d) — a directional light of irradiance C has the radiance
 * coefficients C·Y_i(d) —
 *   ambient a_i = c_i − s·C·Y_i(d)     (i < 9: bands 0, 1 and 2)
 *   main light  = irradiance s·C at normal incidence along d (main_light_colour = s·C/π)
 * with s ∈ [0, 1] the largest fraction whose ambient irradiance stays ≥ 0 everywhere in
 * every channel (a light cannot be taken out further than the light there is): exactly,
 * min over n and channels of E_a(n) ≥ min(0, E_c's own minimum) − 5e-7·B, B = max over
 * channels of Σ_{l≤2} Â_l √((2l+1)/4π) ‖c_l‖ (a bound on |E_c|; an environment with
 * negative lobes of its own may keep them, never deepen them), the minima exact (a 3-band
 * irradiance is a quadratic form on the sphere), s found in double to within 1e-5 below the largest such
 * fraction (a bracket shrunk by cutting planes and bisection; s = 1 when the whole light
 * can be taken out).
 * So ambient + main light = the environment's 3-band irradiance, up to the light's own
 * bands > 2, which engines shade exactly (max(n·l, 0)) where the SH would truncate them.
 * A single distant light gives s = 1 and an ambient of ~0. No main light (band 1 zero,
 * or bands < 2): the ambient is the full first 3 bands. An app that draws NO directional
 * light must use the full SH instead, e.g. dynem_sh_to_unity_l2(l.bands, l.sh, sh, shader)
 * of the snapshot's `sh` (the ambient alone would lack the light).
 *
 * NORMALISATION
 * - Ambient: every ambient SH output (unity_sh, unity_shader, arcore_sh, webxr_sh) makes
 *   its engine's evaluator give E_a(n)/π (Unity's ShadeSH9, ARCore hello_ar's shader with
 *   its sphericalHarmonicFactors) or E_a(n) (three.js getIrradianceAt, which the material
 *   then multiplies by albedo/π): the diffuse ambient is albedo · E_a/π everywhere.
 * - Main light: Unity shades albedo · colour · max(n·l, 0) (no 1/π): main_light_colour is
 *   that colour. ARCore's hello_ar and three.js shade (albedo/π) · I · max(n·l, 0): their
 *   intensity I is π · main_light_colour (= s·C).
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
     * in E_a(n)/π of the ambient (the first 3 bands without the main light, see AMBIENT
     * AND MAIN LIGHT), n in Unity's world (dynem_sh_to_unity_l2 of the ambient). */
    float unity_sh[3][9];
    float unity_shader[7][4];        /* unity_SHAr, SHAg, SHAb, SHBr, SHBg, SHBb, SHC packed
                                        from unity_sh as Unity packs them: ShadeSH9(n) =
                                        SHA·(n, 1) + SHB·(xy, yz, z², zx) + SHC·(x² − y²)
                                        = E_a(n)/π (linear colour space) */
    /* Main (dominant) directional light from band 1 (dynem_sh_dominant_light's direction).
     * 0 when band 1 is zero or bands < 2: then the three fields below are zero (and the
     * ambient is the full first 3 bands). 1 with a zero colour when none of the light can
     * be taken out of the ambient (s = 0). */
    int has_main_light;
    float main_light_direction[3];   /* dynem world, unit, from the surface towards the light
                                        (as ARCore's getEnvironmentalHdrMainLightDirection and
                                        WebXR's primaryLightDirection) */
    float unity_light_forward[3];    /* Unity world, unit: the Light's transform.forward (the
                                        way its light travels: −direction, z negated) */
    float main_light_colour[3];      /* linear RGB: the colour K of a directional light shaded
                                        albedo · K · max(n·l, 0) (Unity): s·C/π, the part of
                                        dynem_sh_dominant_light's C taken out of the ambient
                                        (AMBIENT AND MAIN LIGHT; all of it for a single
                                        distant light). ARCore / three.js intensity: π · K.
                                        A channel may be negative where that channel's
                                        band 1 points away from the luminance direction */
    /* ARCore AMBIENT_INTENSITY mode, LightEstimate.getColorCorrection(), in ARCore's
     * convention: [0..2] RGB scales with G = 1 in GAMMA space (ARCore: "reported in gamma
     * color space"; linear = value^2.2), [3] the mean pixel intensity in gamma space, [0, 1].
     * Computed from the mean radiance over the sphere (band 0 of the whole environment,
     * main light included: it describes the whole scene) seen through the current
     * camera (the correction's inverse applied, when given): (r/g)^(1/2.2), 1, (b/g)^(1/2.2)
     * (a negative ratio gives 0), and the sRGB encoding of its luminance (Rec. 709 weights),
     * clamped to [0, 1]. hello_ar multiplies its gamma-encoded colour by
     * rgb · (intensity / 0.466). All zero when that mean is not positive in G. */
    float arcore_colour_correction[4];
    /* ARCore getEnvironmentalHdrAmbientSphericalHarmonics(): 9 coefficients × RGB,
     * coefficient-major (c0.r c0.g c0.b c1.r …), radiance, in ARCore's basis (the one its
     * hello_ar sample's sphericalHarmonicFactors assume: Y_i = s_i K_i P_i with the signs
     * s = (+ − + − + − + − +), the Condon–Shortley phase of a z-polar basis), dynem world:
     * the sample's shader, Σ a_i f_i P_i(n), gives E_a(n)/π of the ambient (ARCore's own
     * definition: the light besides the main light). */
    float arcore_sh[27];
    /* WebXR XRLightEstimate.sphericalHarmonicsCoefficients: 27 floats in the same
     * coefficient-major layout, order C00, C1-1, C10, C11, C2-2 … C22 (the spec; it names no
     * sign convention nor radiance vs irradiance), radiance, in the basis three.js's
     * SphericalHarmonics3 uses (XREstimatedLight copies the array into its LightProbe):
     * Y_i = K_i P_i, no sign changes; dynem world: getIrradianceAt(n) gives E_a(n) of the
     * ambient (XREstimatedLight adds its DirectionalLight for the main light). */
    float webxr_sh[27];
} dynem_engine_lighting;

/* Fills out from `bands` radiance coefficients (dynem world, dynem/sh.h; 1 ≤ bands ≤
 * DYNEM_SH_MAX_BANDS; only the first 3 bands are used, missing ones count as zero).
 * correction: the current colour correction (its inverse tints the ambient colour as the
 * camera sees it) or NULL or all zero in both members (= identity); it affects only
 * arcore_colour_correction. NULL radiance or out, bands out of range, a non-finite
 * coefficient among the first bands², a non-finite element of correction->matrix or
 * ->inverse, or a matrix set with an all-zero inverse: DYNEM_ERROR_INVALID_ARGUMENT, out
 * untouched. A successful call leaves dynem_last_error() as it was. Cost: a few
 * microseconds (2 to ~6 exact minima when there is a main light). */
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
