#version 430
// Flat shading: the triangle's one value, written to every layer.
flat in vec3 v_beauty;
flat in vec3 v_ambient;
flat in vec3 v_diffuse;
flat in vec3 v_specular;
flat in vec3 v_cue;

#include "aov_outputs.glsl"

uniform bool u_clamp_vertex;  // the clamped colour is the beauty; otherwise the sum of the layers

void main()
{
    if (u_clamp_vertex) {
        write_layers(v_beauty, v_ambient, v_diffuse, v_specular, v_cue);
    } else {
        write_terms(v_ambient, v_diffuse, v_specular, v_cue);
    }
}
