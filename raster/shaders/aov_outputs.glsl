// The float32 draw buffers every fragment shader writes (raster/gl.py reads them back in this
// order): the beauty, the three Phong terms and the depth-cue term unclamped (HDR), and coverage.
layout(location = 0) out vec4 out_beauty;
layout(location = 1) out vec4 out_ambient;
layout(location = 2) out vec4 out_diffuse;
layout(location = 3) out vec4 out_specular;
layout(location = 4) out vec4 out_depth_cue;
layout(location = 5) out float out_coverage;

// The layers and a beauty of their own (interpolated from clamped vertex colours, or their sum).
void write_layers(vec3 beauty, vec3 ambient, vec3 diffuse, vec3 specular, vec3 cue)
{
    out_beauty = vec4(beauty, 1.0);
    out_ambient = vec4(ambient, 1.0);
    out_diffuse = vec4(diffuse, 1.0);
    out_specular = vec4(specular, 1.0);
    out_depth_cue = vec4(cue, 1.0);
    out_coverage = 1.0;
}

void write_terms(vec3 ambient, vec3 diffuse, vec3 specular, vec3 cue)
{
    if (u_clamp_fragment) {  // clamp = "fragment": the pixel's colour clamped (raster/software.py's render loop)
        write_layers(clamped_color(ambient, diffuse, specular, cue, u_clamp_terms), ambient, diffuse, specular, cue);
        return;
    }
    // RenderImage.from_layers' order: ((ambient + diffuse) + specular) + depth cue
    write_layers(ambient + diffuse + specular + cue, ambient, diffuse, specular, cue);
}
