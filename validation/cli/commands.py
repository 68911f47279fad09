"""The subcommands and their one-line help, in the order ``shadecheck --help`` lists them.

Kept apart from the command modules so that the top-level parser can list every command
while importing only the one that runs (start-up time is what every bad-input exit pays).
"""

COMMANDS = {
    "render": "render a scene to EXR (all layers, HDR) or a PNG preview",
    "scenes": "list the built-in scenes",
    "doctor": "say which optional parts (Embree, EGL/OpenGL, Mitsuba) work here",
    "validate": "compare the rasterizers with the ray-traced reference; write an HTML report",
    "compare": "judge an image made elsewhere (EXR, PNG, JPEG, TIFF) against SCENE's references",
    "export": "write SCENE for another renderer: scene.json, meshes/*.ply, scene.glb",
    "crosscheck": "check the ray tracer's diffuse term against Mitsuba 3 (exit 1 when it fails)",
    "references": "render every missing (or, with --update, stale) reference into the store",
    "cost": "time and error of every setting of a knob, with a log-log plot",
    "bench": "performance table: each row against its baseline and target",
    "profiles": "list the pipeline profiles (three.js, OpenGL fixed function ...) and the source of each rule",
}
