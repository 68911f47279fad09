#version 430
// Gouraud shading: interpolated terms of the side of the triangle that faces the viewer.
#include "phong_lighting.glsl"

in vec3 v_position;
in float v_weight;
in vec3 v_ambient;
in vec3 v_diffuse_front;
in vec3 v_specular_front;
in vec3 v_beauty_front;
in vec3 v_diffuse_back;
in vec3 v_specular_back;
in vec3 v_beauty_back;
in vec3 v_cue;

#include "aov_outputs.glsl"

void main()
{
    vec3 geometric = faces[gl_PrimitiveID].normal.xyz;  // indexed draw: primitive = face index
    vec3 position = screen_interpolated(v_position, v_weight);
    bool front = facing_sign(geometric, normalize(u_camera - position)) > 0.0;
    vec3 diffuse = front ? v_diffuse_front : v_diffuse_back;
    vec3 specular = front ? v_specular_front : v_specular_back;
    vec3 ambient = screen_interpolated(v_ambient, v_weight);
    vec3 cue = screen_interpolated(v_cue, v_weight);
    diffuse = screen_interpolated(diffuse, v_weight);
    specular = screen_interpolated(specular, v_weight);
    vec3 beauty = screen_interpolated(front ? v_beauty_front : v_beauty_back, v_weight);
    if (u_depth_cue_fragment && u_depth_cue_mode != 0) {
        fragment_depth_cue(position, ambient, diffuse, specular, beauty, cue);
    }
    if (u_clamp_vertex) {  // interpolated from the clamped vertex colours, not the sum of the layers
        write_layers(beauty, ambient, diffuse, specular, cue);
    } else {
        write_terms(ambient, diffuse, specular, cue);
    }
}
