#version 300 es
// Object fragment shader: albedo x transfer-weighted lighting (reference colour space),
// then the inverse colour correction (into the live camera's colours), then sRGB encoding.
// Untextured variants get the final linear colour from the vertex shader.
precision highp float;
#if DYNEM_TEXTURED
uniform vec4 u_base_color;       // linear RGBA factor
uniform sampler2D u_base_texture; // SRGB8_ALPHA8: sampled values are linear
uniform mat3 u_inv_correction;   // M^-1
uniform vec3 u_inv_offset;       // -M^-1 b
in vec2 v_texcoord;
#endif
in vec3 v_radiance;
out vec4 o_color;

vec3 srgb_encode(vec3 c)
{
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

void main()
{
#if DYNEM_TEXTURED
    vec4 albedo = u_base_color * texture(u_base_texture, v_texcoord);
    vec3 live = u_inv_correction * (albedo.rgb * v_radiance) + u_inv_offset;
#else
    vec3 live = v_radiance;
#endif
    o_color = vec4(srgb_encode(live), 1.0);
}
