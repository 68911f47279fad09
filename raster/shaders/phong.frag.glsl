#version 430
// Phong shading: the equation at every pixel centre, with the interpolated normal renormalized
// (raytrace.renderer.surface_points: the face normal where the face is flat or the interpolated
// normal cancels to nearly zero, then flipped toward the viewer with the face normal).
#include "phong_lighting.glsl"

uniform int u_width;
uniform int u_height;

in vec3 v_position;  // times v_weight
in vec3 v_normal;
in float v_weight;

#include "aov_outputs.glsl"

void main()
{
    Face face = faces[gl_PrimitiveID];  // indexed draw: primitive = face index
    vec3 geometric = face.normal.xyz;
    vec3 position = screen_interpolated(v_position, v_weight);
    vec3 interpolated = screen_interpolated(v_normal, v_weight);
    float len = length(interpolated);
    bool usable = face.info.y != 0u && len > 1e-6;
    vec3 normal = usable ? interpolated / len : geometric;
    vec3 toward_eye = normalize(u_camera - position);
    float side = facing_sign(geometric, toward_eye);
    vec3 to_viewer = lobe_viewer(toward_eye);
    // The pixel index i*W + j picks the area-light streams, as the ray tracer's ray index does
    // at one sample per pixel; shadecheck's row 0 is the top row, GL's the bottom one.
    uint row = uint(u_height) - 1u - uint(gl_FragCoord.y);
    uint pixel = row * uint(u_width) + uint(gl_FragCoord.x);
    vec3 ambient, diffuse, specular, cue;
    shade(position, normal * side, to_viewer, materials[face.info.x], pixel, ambient, diffuse, specular, cue);
    write_terms(ambient, diffuse, specular, cue);
}
