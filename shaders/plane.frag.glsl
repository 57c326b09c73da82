#version 300 es
// Shadow-plane fragment shader: alpha = opacity * fade * (1 - E_with / E_without).
precision highp float;
uniform vec4 u_shadow; // rgb: sRGB-encoded colour, a: opacity
in float v_e_with;
in float v_e_without;
in float v_fade;
out vec4 o_color;

void main()
{
    float a = v_e_without > 1e-8 ? clamp(1.0 - v_e_with / v_e_without, 0.0, 1.0) : 0.0;
    o_color = vec4(u_shadow.rgb, a * v_fade * u_shadow.a);
}
