#version 300 es
// Object vertex shader: radiance transfer S = sum_lm T_lm L'_lm per vertex (albedo 1).
// The renderer inserts `#define DYNEM_NVEC n` (vec4 transfer attributes used,
// ceil(bands^2/4), 1..13) after the #version line: one variant per band count.
// Per-vertex evaluation is exact here: S is linear in T, so interpolating S equals
// interpolating T. `#define DYNEM_TEXTURED 0|1`: without a base colour texture the
// texcoord attribute and varying are compiled out (fewer interpolants per triangle).
precision highp float;
uniform mat4 u_mvp;
uniform vec3 u_sh[DYNEM_NVEC * 4]; // object-frame lighting, zero-padded
#if !DYNEM_TEXTURED
// Untextured: albedo and the (affine) inverse correction are applied here, exactly, since
// both commute with interpolation; the fragment shader only encodes.
uniform vec4 u_base_color;
uniform mat3 u_inv_correction;
uniform vec3 u_inv_offset;
#endif
layout(location = 0) in vec3 a_position;
#if DYNEM_TEXTURED
layout(location = 1) in vec2 a_texcoord;
#endif
layout(location = 2) in vec4 a_t0;
#if DYNEM_NVEC > 1
layout(location = 3) in vec4 a_t1;
#endif
#if DYNEM_NVEC > 2
layout(location = 4) in vec4 a_t2;
#endif
#if DYNEM_NVEC > 3
layout(location = 5) in vec4 a_t3;
#endif
#if DYNEM_NVEC > 4
layout(location = 6) in vec4 a_t4;
#endif
#if DYNEM_NVEC > 5
layout(location = 7) in vec4 a_t5;
#endif
#if DYNEM_NVEC > 6
layout(location = 8) in vec4 a_t6;
#endif
#if DYNEM_NVEC > 7
layout(location = 9) in vec4 a_t7;
#endif
#if DYNEM_NVEC > 8
layout(location = 10) in vec4 a_t8;
#endif
#if DYNEM_NVEC > 9
layout(location = 11) in vec4 a_t9;
#endif
#if DYNEM_NVEC > 10
layout(location = 12) in vec4 a_t10;
#endif
#if DYNEM_NVEC > 11
layout(location = 13) in vec4 a_t11;
#endif
#if DYNEM_NVEC > 12
layout(location = 14) in vec4 a_t12;
#endif
out vec3 v_radiance; // textured: S; untextured: the live-camera colour
#if DYNEM_TEXTURED
out vec2 v_texcoord;
#endif
#define ACC(t, i) s += t.x * u_sh[i] + t.y * u_sh[i + 1] + t.z * u_sh[i + 2] + t.w * u_sh[i + 3]
void main()
{
    vec3 s = vec3(0.0);
    ACC(a_t0, 0);
#if DYNEM_NVEC > 1
    ACC(a_t1, 4);
#endif
#if DYNEM_NVEC > 2
    ACC(a_t2, 8);
#endif
#if DYNEM_NVEC > 3
    ACC(a_t3, 12);
#endif
#if DYNEM_NVEC > 4
    ACC(a_t4, 16);
#endif
#if DYNEM_NVEC > 5
    ACC(a_t5, 20);
#endif
#if DYNEM_NVEC > 6
    ACC(a_t6, 24);
#endif
#if DYNEM_NVEC > 7
    ACC(a_t7, 28);
#endif
#if DYNEM_NVEC > 8
    ACC(a_t8, 32);
#endif
#if DYNEM_NVEC > 9
    ACC(a_t9, 36);
#endif
#if DYNEM_NVEC > 10
    ACC(a_t10, 40);
#endif
#if DYNEM_NVEC > 11
    ACC(a_t11, 44);
#endif
#if DYNEM_NVEC > 12
    ACC(a_t12, 48);
#endif
#if DYNEM_TEXTURED
    v_radiance = s;
    v_texcoord = a_texcoord;
#else
    v_radiance = u_inv_correction * (u_base_color.rgb * s) + u_inv_offset;
#endif
    gl_Position = u_mvp * vec4(a_position, 1.0);
}
