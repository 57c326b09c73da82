#version 300 es
// Shadow-plane vertex shader: luminance of sum T L with the object present and absent.
// The renderer inserts `#define DYNEM_NVEC n` (ceil(bands^2/4), 1..7).
precision highp float;
uniform mat4 u_mvp;
uniform vec3 u_sh[DYNEM_NVEC * 4];
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec4 a_w0;
layout(location = 8) in vec4 a_o0;
layout(location = 15) in float a_fade; // border fade, 1 inside
#if DYNEM_NVEC > 1
layout(location = 2) in vec4 a_w1;
layout(location = 9) in vec4 a_o1;
#endif
#if DYNEM_NVEC > 2
layout(location = 3) in vec4 a_w2;
layout(location = 10) in vec4 a_o2;
#endif
#if DYNEM_NVEC > 3
layout(location = 4) in vec4 a_w3;
layout(location = 11) in vec4 a_o3;
#endif
#if DYNEM_NVEC > 4
layout(location = 5) in vec4 a_w4;
layout(location = 12) in vec4 a_o4;
#endif
#if DYNEM_NVEC > 5
layout(location = 6) in vec4 a_w5;
layout(location = 13) in vec4 a_o5;
#endif
#if DYNEM_NVEC > 6
layout(location = 7) in vec4 a_w6;
layout(location = 14) in vec4 a_o6;
#endif
out float v_e_with;
out float v_e_without;
out float v_fade;
const vec3 LUMA = vec3(0.2126, 0.7152, 0.0722);
#define ACC(s, t, i) s += t.x * u_sh[i] + t.y * u_sh[i + 1] + t.z * u_sh[i + 2] + t.w * u_sh[i + 3]
void main()
{
    vec3 w = vec3(0.0);
    vec3 o = vec3(0.0);
    ACC(w, a_w0, 0);
    ACC(o, a_o0, 0);
#if DYNEM_NVEC > 1
    ACC(w, a_w1, 4);
    ACC(o, a_o1, 4);
#endif
#if DYNEM_NVEC > 2
    ACC(w, a_w2, 8);
    ACC(o, a_o2, 8);
#endif
#if DYNEM_NVEC > 3
    ACC(w, a_w3, 12);
    ACC(o, a_o3, 12);
#endif
#if DYNEM_NVEC > 4
    ACC(w, a_w4, 16);
    ACC(o, a_o4, 16);
#endif
#if DYNEM_NVEC > 5
    ACC(w, a_w5, 20);
    ACC(o, a_o5, 20);
#endif
#if DYNEM_NVEC > 6
    ACC(w, a_w6, 24);
    ACC(o, a_o6, 24);
#endif
    v_e_with = dot(w, LUMA);
    v_e_without = dot(o, LUMA);
    v_fade = a_fade;
    gl_Position = u_mvp * vec4(a_position, 1.0);
}
