#version 300 es
// Object fragment shader: albedo x transfer-weighted lighting (reference colour space),
// then the inverse colour correction (into the live camera's colours), then sRGB encoding.
precision highp float;
uniform vec4 u_base_color;       // linear RGBA factor
#if DYNEM_TEXTURED
uniform sampler2D u_base_texture; // SRGB8_ALPHA8: sampled values are linear
in vec2 v_texcoord;
#endif
uniform mat3 u_inv_correction;   // M^-1
uniform vec3 u_inv_offset;       // -M^-1 b
in vec3 v_radiance;
out vec4 o_color;

vec3 srgb_encode(vec3 c)
{
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

void main()
{
    vec4 albedo = u_base_color;
#if DYNEM_TEXTURED
    albedo *= texture(u_base_texture, v_texcoord);
#endif
    vec3 reference = albedo.rgb * v_radiance;
    vec3 live = u_inv_correction * reference + u_inv_offset;
    o_color = vec4(srgb_encode(live), 1.0);
}
