#version 430
// Flat shading: the triangle's one value, written to every layer.
flat in vec3 v_ambient;
flat in vec3 v_diffuse;
flat in vec3 v_specular;
flat in vec3 v_cue;

#include "aov_outputs.glsl"

void main()
{
    write_terms(v_ambient, v_diffuse, v_specular, v_cue);
}
