#version 430
// Flat shading: the triangle's one value, written to every layer; or, under flat = "fragment",
// the equation at every pixel centre with the face normal (flipped toward the viewer), as
// raster/software.py shade_phong(face_normal=True).
#include "phong_lighting.glsl"

flat in vec3 v_beauty;
flat in vec3 v_ambient;
flat in vec3 v_diffuse;
flat in vec3 v_specular;
flat in vec3 v_cue;
in vec3 v_position;  // times v_weight
in float v_weight;

#include "aov_outputs.glsl"

uniform bool u_flat_fragment;
uniform int u_width;
uniform int u_height;

void main()
{
    vec3 position = screen_interpolated(v_position, v_weight);
    if (u_flat_fragment) {
        Face face = faces[gl_PrimitiveID];  // non-indexed draw of whole faces: primitive = face index
        vec3 toward_eye = normalize(u_camera - position);
        vec3 normal = face.normal.xyz * facing_sign(face.normal.xyz, toward_eye);
        // The pixel index i*W + j picks the area-light streams, as in phong.frag.glsl.
        uint row = uint(u_height) - 1u - uint(gl_FragCoord.y);
        uint pixel = row * uint(u_width) + uint(gl_FragCoord.x);
        vec3 ambient, diffuse, specular, cue;
        shade(position, normal, lobe_viewer(toward_eye), materials[face.info.x], pixel, ambient, diffuse, specular,
              cue);
        write_terms(ambient, diffuse, specular, cue);
        return;
    }
    vec3 ambient = v_ambient, diffuse = v_diffuse, specular = v_specular, cue = v_cue, beauty = v_beauty;
    if (u_depth_cue_fragment && u_depth_cue_mode != 0) {
        fragment_depth_cue(position, ambient, diffuse, specular, beauty, cue);
    }
    if (u_clamp_vertex) {
        write_layers(beauty, ambient, diffuse, specular, cue);
    } else {
        write_terms(ambient, diffuse, specular, cue);
    }
}
