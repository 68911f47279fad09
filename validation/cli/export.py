"""``shadecheck export``: the scene exactly as the reference sees it, for a renderer this project did not write."""

from __future__ import annotations

import json

from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    from shadecheck.validation.cli.options import add_scene_overrides

    p = sub.add_parser(
        "export", help=COMMANDS["export"],
        description="Write DIR/scene.json (camera with OpenGL view and projection matrices, materials, objects, "
                    "lights, pipeline conventions), DIR/meshes/*.ply (world-space triangles with the normals the "
                    "reference shades with) and DIR/scene.glb (glTF 2.0 with camera and KHR_lights_punctual).")
    p.add_argument("scene", help="scene file or built-in scene name")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="the folder to write: new, empty, or a previous export (replaced); a folder holding "
                        "other files is refused, never emptied")
    add_scene_overrides(p)
    p.add_argument("--json", action="store_true",
                   help="print scene.json's path and summary as JSON (cannot_render: pipeline → what it cannot "
                        "render and why)")
    p.set_defaults(func=run)


def run(args) -> int:
    import shadecheck
    from shadecheck.validation.cli.options import scene_from_args

    summary = shadecheck.export(scene_from_args(args), args.output)
    if args.json:
        print(json.dumps({k: v for k, v in summary.to_dict().items() if k != "scene"}))
    else:
        print(f"export: {summary.scene} → {summary.scene_json} ({summary.objects} meshes, {summary.lights} lights, "
              f"scene.glb beside it)")
        for pipeline, reason in summary.cannot_render.items():
            print(f"export: {pipeline} cannot render {summary.scene} as exported: {reason}")
    return 0
