#version 430
// Phong shading: positions and normals interpolated (perspective-correct, or in the image plane),
// the equation evaluated per fragment.
#include "phong_lighting.glsl"
in vec4 in_clip;       // clip-space position, computed in float64 by raster/gl.py
in vec3 in_position;   // world space
in vec3 in_normal;     // unit vertex normal

out vec3 v_position;  // both times v_weight (see interpolation_weight)
out vec3 v_normal;
out float v_weight;

void main()
{
    gl_Position = in_clip;
    float w = interpolation_weight(in_clip);
    v_weight = w;
    v_position = in_position * w;
    v_normal = in_normal * w;
}
