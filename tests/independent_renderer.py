"""A tiny rasterizer-by-ray-casting that knows nothing of shadecheck but ``shadecheck export``'s output.

    python tests/independent_renderer.py EXPORT_DIR OUTPUT.exr|OUTPUT.png SHADING

It reads scene.json and meshes/*.ply only, builds each pixel centre's ray from the exported view and
projection matrices (so it also checks that they put pixel centres where the reference's rays go),
finds the nearest triangle by brute force, and shades as the mode says: per pixel (phong), at the
three vertices interpolated with the hit's barycentrics (gouraud), once per triangle at its
centroid (flat). Point and directional lights, local illumination, two-sided. Like a GL pipeline it
keeps only what lies between the exported near and far planes. SHADECHECK_TEST_SNAP_BITS = N snaps
the projected vertices to 1/2^N pixel as a GPU does (coverage and weights from the snapped
triangles, the original vertex attributes interpolated). Environment variables plant bugs for the
tests: SHADECHECK_TEST_BUG = "no-specular" | "no-ambient" | "fail" | "sleep" | "nothing" |
"shift-eighth" (every projected vertex 1/8 px off, right and down, after any snapping).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def read_ply(path: Path):
    import trimesh

    m = trimesh.load(path, process=False)
    normals = np.asarray(m._cache["vertex_normals"]) if "vertex_normals" in m._cache else np.asarray(m.vertex_normals)
    return np.asarray(m.vertices, float), np.asarray(m.faces), normals


def shade(scene, material, p, n, v):
    """The Phong equation at points p (N, 3) with unit normals n and unit directions to the viewer v."""
    bug = os.environ.get("SHADECHECK_TEST_BUG", "")
    ka, kd, ks, exponent = (np.asarray(material[k], float) for k in ("ka", "kd", "ks", "n"))
    out = np.zeros((len(p), 3)) if bug == "no-ambient" else np.broadcast_to(np.asarray(scene["ambient"]) * ka, (len(p), 3)).copy()
    for light in scene["lights"]:
        if light["type"] == "point":
            to = np.asarray(light["position"]) - p
            d = np.linalg.norm(to, axis=1)
            L = to / d[:, None]
            c0, c1, c2 = light["attenuation"]
            incident = np.asarray(light["intensity"])[None] / (c0 + c1 * d + c2 * d * d)[:, None]
        elif light["type"] == "directional":
            L = np.broadcast_to(-np.asarray(light["direction"]), p.shape)
            incident = np.broadcast_to(np.asarray(light["intensity"]), p.shape)
        else:
            raise SystemExit("this renderer has no area lights")
        cos = (n * L).sum(1)
        out += incident * kd * np.maximum(cos, 0)[:, None]
        if bug == "no-specular":
            continue
        if material["specular_model"] == "blinn-phong":
            h = L + v
            lobe = np.clip((n * h).sum(1) / np.linalg.norm(h, axis=1), 0, 1)
        else:
            r = 2 * cos[:, None] * n - L
            lobe = np.clip((r * v).sum(1), 0, 1)
        out += np.where((cos > 0)[:, None], incident * ks * (lobe ** exponent)[:, None], 0)
    return out


def moved_to_window_grid(verts, view, proj, w, h, bits, shift):
    """Vertices (N, 3) moved, each at its own clip w, so that they project onto their window position
    rounded to 1/2^bits px (bits None: not rounded) plus ``shift`` px in x and y (rows downward)."""
    clip = np.c_[verts, np.ones(len(verts))] @ (proj @ view).T
    front = clip[:, 3] > 0
    cw = np.where(front, clip[:, 3], 1.0)
    x = (clip[:, 0] / cw + 1) * 0.5 * w
    y = (1 - clip[:, 1] / cw) * 0.5 * h
    if bits is not None:
        x, y = np.round(x * 2.0 ** bits) / 2.0 ** bits, np.round(y * 2.0 ** bits) / 2.0 ** bits
    x, y = x + shift, y + shift
    moved = np.c_[(2 * x / w - 1) * cw, (1 - 2 * y / h) * cw, clip[:, 2], cw] @ np.linalg.inv(proj @ view).T
    return np.where(front[:, None], moved[:, :3] / moved[:, 3:], verts)


def main(export_dir: str, output: str, shading: str) -> None:
    bug = os.environ.get("SHADECHECK_TEST_BUG", "")
    if bug == "fail":
        print("renderer: giving up on purpose", file=sys.stderr)
        raise SystemExit(3)
    if bug == "sleep":
        time.sleep(60)
    if bug == "nothing":
        return
    folder = Path(export_dir)
    scene = json.loads((folder / "scene.json").read_text())
    cam = scene["camera"]
    w, h = cam["width"], cam["height"]
    view, proj = np.asarray(cam["view"]), np.asarray(cam["projection"])
    inverse = np.linalg.inv(proj @ view)
    j, i = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    ndc = np.stack([2 * j / w - 1, 1 - 2 * i / h], -1).reshape(-1, 2)  # row 0 is the top
    near = np.c_[ndc, -np.ones(len(ndc)), np.ones(len(ndc))] @ inverse.T
    far = np.c_[ndc, np.ones(len(ndc)), np.ones(len(ndc))] @ inverse.T
    near, far = near[:, :3] / near[:, 3:], far[:, :3] / far[:, 3:]
    eye = np.asarray(cam["position"], float)
    dirs = far - near
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    forward = -view[2, :3]
    depth_per_t = dirs @ forward  # view depth of a hit = t · (d · forward)
    snap_bits = os.environ.get("SHADECHECK_TEST_SNAP_BITS")
    snap_bits = int(snap_bits) if snap_bits else None
    shift = 0.125 if bug == "shift-eighth" else 0.0
    best = np.full(len(dirs), np.inf)
    image = np.zeros((len(dirs), 3))
    hit_any = np.zeros(len(dirs), bool)
    for obj in scene["objects"]:
        verts, faces, normals = read_ply(folder / obj["mesh"])
        material = scene["materials"][obj["material"]]
        cast = verts  # the geometry coverage and weights come from
        if snap_bits is not None or shift:
            cast = moved_to_window_grid(verts, view, proj, w, h, snap_bits, shift)
        a, b, c = cast[faces[:, 0]], cast[faces[:, 1]], cast[faces[:, 2]]
        e1, e2 = b - a, c - a
        pvec = np.cross(dirs[:, None], e2[None])                     # Möller–Trumbore, all pairs
        det = (e1[None] * pvec).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tvec = eye[None, None] - a[None]
            u = (tvec * pvec).sum(-1) * inv
            q = np.cross(tvec, e1[None])
            v = (dirs[:, None] * q).sum(-1) * inv
            t = (e2[None] * q).sum(-1) * inv
        ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        ok &= (t * depth_per_t[:, None] >= cam["near"]) & (t * depth_per_t[:, None] <= cam["far"])  # clipped
        t = np.where(ok, t, np.inf)
        k = np.argmin(t, axis=1)
        tk = t[np.arange(len(dirs)), k]
        win = tk < best
        if not win.any():
            continue
        px = np.flatnonzero(win)
        tri, tt = k[px], tk[px]
        uu, vv = u[px, tri], v[px, tri]
        bary = np.stack([1 - uu - vv, uu, vv], 1)
        oa = verts[faces[tri]]  # the original corners: what the attributes come from
        face_n = np.cross(oa[:, 1] - oa[:, 0], oa[:, 2] - oa[:, 0])
        face_n /= np.linalg.norm(face_n, axis=1, keepdims=True)
        corner_n = normals[faces[tri]]                                # (P, 3, 3)
        face_n = np.where(((corner_n.sum(1) * face_n).sum(1) >= 0)[:, None], face_n, -face_n)
        side = np.where((face_n * -dirs[px]).sum(1) >= 0, 1.0, -1.0)[:, None]  # two-sided
        if shading == "phong":
            p = (bary[:, :, None] * oa).sum(1)  # on the ray, unless the vertices were moved
            n = (bary[:, :, None] * corner_n).sum(1)
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            to_eye = eye - p
            value = shade(scene, material, p, n * side, to_eye / np.linalg.norm(to_eye, axis=1, keepdims=True))
        elif shading == "gouraud":
            value = np.zeros((len(px), 3))
            for corner in range(3):
                p = verts[faces[tri, corner]]
                view_dir = (eye - p) / np.linalg.norm(eye - p, axis=1, keepdims=True)
                value += bary[:, corner:corner + 1] * shade(scene, material, p, corner_n[:, corner] * side, view_dir)
        else:
            p = verts[faces[tri]].mean(1)
            view_dir = (eye - p) / np.linalg.norm(eye - p, axis=1, keepdims=True)
            value = shade(scene, material, p, face_n * side, view_dir)
        image[px], best[px], hit_any[px] = value, tt, True
    rgb = image.reshape(h, w, 3).astype(np.float32)
    alpha = hit_any.reshape(h, w).astype(np.float32)
    if output.endswith(".png"):
        from PIL import Image

        x = np.clip(rgb, 0, 1)
        srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
        Image.fromarray((srgb * 255 + 0.5).astype(np.uint8)).save(output)
    else:
        import OpenEXR

        channels = {c: np.ascontiguousarray(rgb[..., k]) for k, c in enumerate("RGB")}
        channels["A"] = alpha
        OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, channels).write(output)


if __name__ == "__main__":
    main(*sys.argv[1:4])
