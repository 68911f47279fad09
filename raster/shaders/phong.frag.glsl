#version 430
// Phong shading: the equation at every pixel centre, with the interpolated normal renormalized
// (raytrace.renderer.surface_points: the face normal where the face is flat or the interpolated
// normal cancels to nearly zero, then flipped toward the viewer with the face normal).
#include "phong_lighting.glsl"

uniform int u_width;
uniform int u_height;

in vec3 v_position;
in vec3 v_normal;

#include "aov_outputs.glsl"

void main()
{
    Face face = faces[gl_PrimitiveID];  // indexed draw: primitive = face index
    vec3 geometric = face.normal.xyz;
    float len = length(v_normal);
    bool usable = face.info.y != 0u && len > 1e-6;
    vec3 normal = usable ? v_normal / len : geometric;
    vec3 to_viewer = normalize(u_camera - v_position);
    float side = facing_sign(geometric, to_viewer);
    // The pixel index i*W + j picks the area-light streams, as the ray tracer's ray index does
    // at one sample per pixel; shadecheck's row 0 is the top row, GL's the bottom one.
    uint row = uint(u_height) - 1u - uint(gl_FragCoord.y);
    uint pixel = row * uint(u_width) + uint(gl_FragCoord.x);
    vec3 ambient, diffuse, specular, cue;
    shade(v_position, normal * side, to_viewer, materials[face.info.x], pixel, ambient, diffuse, specular, cue);
    write_terms(ambient, diffuse, specular, cue);
}
