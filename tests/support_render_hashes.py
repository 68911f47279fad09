"""Render hashes before/after a refactor: sha256 of every layer of small renders of the built-in scenes.

Run: python tests/support_render_hashes.py OUT.json [--engines raster,gl,opengl,raytrace]
Then compare two OUT files with --compare A.json B.json. Not a test (no assertions run by pytest).
"""

from __future__ import annotations

import hashlib
import json
import re
import sys

import numpy as np

PROFILES = ("textbook", "opengl-fixed-function", "threejs-phong", "threejs-gouraud", "threejs-lambert")
EXTRA = ({"clamp": "vertex", "interpolation": "screen", "viewer": "infinite"},
         {"subpixel_bits": 4, "facing": "winding", "subpixel_weights": "exact"},
         {"area_sampling": "fixed", "flat": "provoking", "depth_cue_at": "fragment"})


def _digest(result) -> str:
    h = hashlib.sha256()
    img = result.image
    for name in ("beauty", "ambient", "diffuse", "specular", "alpha", "depth_cue", "edge_distance"):
        a = getattr(img, name)
        if a is not None:
            h.update(name.encode())
            h.update(np.ascontiguousarray(a, np.float32).tobytes())
    return h.hexdigest()


def main(out: str, engines: list[str]) -> None:
    from shadecheck.scenes.loader import builtin_names, load_scene
    from shadecheck.validation.engines import EngineUnavailable, engine_modes, render_with

    hashes = {}
    for name in builtin_names(include_hard=True):
        base = load_scene(name).with_overrides(width=48, height=36, spp=1, area_samples=4)
        hard = name.startswith("hard/")
        variants = [("p=" + p, {"profile": p}) for p in (PROFILES[:4] if hard else PROFILES)]
        if not hard:
            variants += [("x=" + json.dumps(x, sort_keys=True), x) for x in EXTRA]
        for vname, raster in variants:
            try:
                scene = base.with_overrides(raster=raster)
            except Exception as e:  # a falloff the profile cannot express
                hashes[f"{name}|{vname}"] = "refused: " + str(e).splitlines()[0]
                continue
            for eng in engines:
                modes = engine_modes(eng) or (None,)
                if eng == "raytrace":
                    modes = (None, "flat", "gouraud", "phong")
                for mode in modes:
                    if eng == "raytrace" and mode is None and not vname.startswith("p=") :
                        continue
                    key = f"{name}|{vname}|{eng}|{mode}"
                    try:
                        r = render_with(eng, scene, shading=mode, threads=1)
                        hashes[key] = _digest(r)
                    except EngineUnavailable as e:
                        hashes[key] = "unavailable: " + str(e).splitlines()[0]
                    except Exception as e:
                        hashes[key] = "error: " + type(e).__name__ + ": " + str(e).splitlines()[0]
        print(name, len(hashes), file=sys.stderr, flush=True)
    with open(out, "w") as f:
        json.dump(hashes, f, indent=0, sort_keys=True)


def compare(a: str, b: str) -> int:
    ha, hb = json.load(open(a)), json.load(open(b))
    norm = lambda v: None if v is None else re.sub(r"\S*/scenes/library/", "LIBRARY/", v)
    diff = [k for k in sorted(set(ha) | set(hb)) if norm(ha.get(k)) != norm(hb.get(k))]
    real = sum(1 for v in ha.values() if len(v) == 64)
    for k in diff[:40]:
        print("DIFF", k, ha.get(k, "")[:70], "|", hb.get(k, "")[:70])
    print(f"{len(ha)} keys, {real} renders hashed, {len(diff)} differ")
    return 1 if diff else 0


if __name__ == "__main__":
    if sys.argv[1] == "--compare":
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    engines = sys.argv[3].split(",") if len(sys.argv) > 3 else ["raster", "gl", "opengl", "raytrace"]
    main(sys.argv[1], engines)
