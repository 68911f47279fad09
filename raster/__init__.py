"""The rasterized shading under test: a numpy z-buffer rasterizer and an OpenGL backend."""
