"""The VTK worker process: renders exports with VTK on Mesa EGL, one request at a time.

Run as ``python -m shadecheck.validation.interop.vtk.worker`` by :mod:`.host`. VTK is imported here
only, after ``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` is set, so its EGL context never shares a
process (or a current context) with the gl engine's. Requests are JSON lines on stdin; each answer is a
JSON line on the original stdout followed by its ``nbytes`` of float32 RGBA pixels (rows top first).
stdout is moved aside before VTK loads (file descriptor 1 then points at stderr), so nothing VTK prints
can corrupt the answers. The worker exits at the end of stdin, i.e. when its parent closes the pipe or
dies.

Everything comes from the export (scene.json, meshes/*.ply) and its ``pipelines.vtk`` section; the
planted set-up mistakes (tests only) each change one parameter as a user could.
"""

from __future__ import annotations

import json
import os
import sys
import time

MISTAKES = ("attenuation", "exponent", "positional-off")


def _plant(mistake: str | None, mapping: dict) -> None:
    """One wrong parameter: the attenuation's coefficients reversed (c2, c1, c0), the exponent doubled,
    or SetPositional forgotten (the point light becomes a directional one from Position to FocalPoint)."""
    for light in mapping["lights"]:
        p = light.get("parameters")
        if not p:
            continue
        if mistake == "attenuation" and p.get("Positional"):
            p["AttenuationValues"] = p["AttenuationValues"][::-1]
        if mistake == "positional-off" and p.get("Positional"):
            p["Positional"] = False
    for m in mapping["materials"].values():
        if mistake == "exponent":
            m["parameters"]["SpecularPower"] = min(128.0, 2.0 * m["parameters"]["SpecularPower"])


def _wound(vtk, numpy_support, poly) -> None:
    """Each triangle wound counter-clockwise about its vertex normals (VTK's front faces, gl_FrontFacing)."""
    import numpy as np

    cells = numpy_support.vtk_to_numpy(poly.GetPolys().GetData()).reshape(-1, 4).copy()
    points = numpy_support.vtk_to_numpy(poly.GetPoints().GetData()).astype(np.float64)
    normals = numpy_support.vtk_to_numpy(poly.GetPointData().GetNormals()).astype(np.float64)
    f = cells[:, 1:]
    cross = np.cross(points[f[:, 1]] - points[f[:, 0]], points[f[:, 2]] - points[f[:, 0]])
    turn = np.einsum("ij,ij->i", cross, normals[f].sum(axis=1)) < 0
    f[turn] = f[turn][:, [1, 0, 2]]
    cells[:, 1:] = f
    polys = vtk.vtkCellArray()
    polys.SetCells(len(cells), numpy_support.numpy_to_vtkIdTypeArray(cells.ravel(), deep=True))
    poly.SetPolys(polys)


def _actor(vtk, numpy_support, path: str, prop: dict, interpolation: str):
    reader = vtk.vtkPLYReader()
    reader.SetFileName(path)
    reader.Update()
    poly = vtk.vtkPolyData()
    poly.DeepCopy(reader.GetOutput())
    if poly.GetPointData().GetNormals() is None:
        raise ValueError(f"{path}: the export's mesh has no vertex normals")
    _wound(vtk, numpy_support, poly)
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    mapper.ScalarVisibilityOff()
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    p = actor.GetProperty()
    getattr(p, f"SetInterpolationTo{interpolation}")()
    for key in ("Ambient", "AmbientColor", "Diffuse", "DiffuseColor", "Specular", "SpecularColor", "SpecularPower",
                "Opacity", "BackfaceCulling", "Lighting"):
        value = prop[key]
        getattr(p, f"Set{key}")(*value) if isinstance(value, list) else getattr(p, f"Set{key}")(value)
    return actor


def _light(vtk, entry: dict):
    p = entry["parameters"]
    light = vtk.vtkLight()
    light.SetLightTypeToSceneLight()
    light.SetPositional(bool(p["Positional"]))
    light.SetPosition(*p["Position"])
    light.SetFocalPoint(*p["FocalPoint"])
    light.SetColor(*p["Color"])
    light.SetIntensity(p["Intensity"])
    if "ConeAngle" in p:
        light.SetConeAngle(p["ConeAngle"])
    if "AttenuationValues" in p:
        light.SetAttenuationValues(*p["AttenuationValues"])
    return light


def render(vtk, numpy_support, request: dict) -> tuple[dict, bytes]:
    """Render ``request["export"]`` in ``request["mode"]``: (information, float32 RGBA bytes, rows top first)."""
    import numpy as np
    from vtkmodules.vtkRenderingOpenGL2 import vtkFramebufferPass, vtkRenderStepsPass, vtkTextureObject

    t0 = time.perf_counter()
    folder = request["export"]
    with open(os.path.join(folder, "scene.json"), encoding="utf-8") as fh:
        description = json.load(fh)
    mapping = description["pipelines"]["vtk"]
    _plant(request.get("mistake"), mapping)
    mode = mapping["modes"].get(request["mode"])
    if mode is None or "unsupported" in mode:
        raise ValueError(f"no {request['mode']} mode: {mode['unsupported'] if mode else 'unknown mode'}")
    if mapping["unsupported"]:
        raise ValueError("VTK cannot draw this scene: " + "; ".join(mapping["unsupported"]))
    width, height = description["camera"]["width"], description["camera"]["height"]
    r = mapping["renderer"]["parameters"]

    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(int(r["OffScreenRendering"]))
    window.SetMultiSamples(r["MultiSamples"])
    window.SetAlphaBitPlanes(int(r["AlphaBitPlanes"]))
    window.SetSize(width, height)
    renderer = vtk.vtkRenderer()
    window.AddRenderer(renderer)
    renderer.SetAutomaticLightCreation(int(r["AutomaticLightCreation"]))
    renderer.SetLightFollowCamera(int(r["LightFollowCamera"]))
    renderer.SetTwoSidedLighting(int(r["TwoSidedLighting"]))
    renderer.SetUseShadows(int(r["UseShadows"]))
    renderer.SetUseFXAA(bool(r["UseFXAA"]))
    renderer.SetUseDepthPeeling(int(r["UseDepthPeeling"]))
    renderer.SetBackground(*r["Background"])
    renderer.SetBackgroundAlpha(r["BackgroundAlpha"])
    for obj in description["objects"]:
        renderer.AddActor(_actor(vtk, numpy_support, os.path.join(folder, obj["mesh"]),
                                 mapping["materials"][obj["material"]]["parameters"], mode["interpolation"]))
    for entry in mapping["lights"]:
        renderer.AddLight(_light(vtk, entry))
    if not mapping["lights"]:  # without any light VTK draws the unlit diffuse colour: add a black one
        dark = vtk.vtkLight()
        dark.SetLightTypeToSceneLight()
        dark.SetIntensity(0.0)
        renderer.AddLight(dark)
    c = mapping["camera"]["parameters"]
    camera = renderer.GetActiveCamera()
    camera.SetPosition(*c["Position"])
    camera.SetFocalPoint(*c["FocalPoint"])
    camera.SetViewUp(*c["ViewUp"])
    camera.SetUseHorizontalViewAngle(int(c["UseHorizontalViewAngle"]))
    camera.SetViewAngle(c["ViewAngle"])
    camera.SetClippingRange(*c["ClippingRange"])
    formats = {"Float32": vtkTextureObject.Float32}
    framebuffer = vtkFramebufferPass()
    framebuffer.SetColorFormat(formats[r["pass"]["ColorFormat"]])
    framebuffer.SetDepthFormat(formats[r["pass"]["DepthFormat"]])
    framebuffer.SetDelegatePass(vtkRenderStepsPass())
    renderer.SetPass(framebuffer)
    t1 = time.perf_counter()
    window.Render()
    texture = framebuffer.GetColorTexture()
    pixels = np.zeros((height, width, 4), np.float32)
    if not texture.Download().Download2D(vtk.VTK_FLOAT, pixels, [width, height], 4, [0, 0]):
        raise RuntimeError("vtkTextureObject.Download of the float colour texture failed")
    t2 = time.perf_counter()
    info = {"vtk": vtk.vtkVersion.GetVTKVersion(), "renderer": _gl_renderer(window),
            "texture_type": texture.GetVTKDataType(), "window": type(window).__name__,
            "seconds": {"setup": t1 - t0, "draw_and_read": t2 - t1}}
    info.update(_gl_ints())
    window.Finalize()
    return info, np.ascontiguousarray(pixels[::-1]).tobytes()  # GL's row 0 is the bottom one


def _gl_renderer(window) -> str:
    text = window.ReportCapabilities()
    for line in text.splitlines():
        if line.startswith("OpenGL renderer string:"):
            return line.split(":", 1)[1].strip()
    return "?"


def _gl_ints() -> dict:
    """GL_SUBPIXEL_BITS of the current (VTK's) context, read through PyOpenGL where it is installed."""
    try:
        from OpenGL import GL

        return {"subpixel_bits": int(GL.glGetIntegerv(GL.GL_SUBPIXEL_BITS))}
    except Exception as exc:  # PyOpenGL missing or no current context: the engine states it unknown
        return {"subpixel_bits": None, "subpixel_error": f"{type(exc).__name__}: {exc}"}


def main() -> None:
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # VTK's and Mesa's prints go to stderr, never into the answers
    os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import vtk
    from vtkmodules.util import numpy_support

    log = vtk.vtkStringOutputWindow()
    vtk.vtkOutputWindow.SetInstance(log)
    seen = 0
    for line in sys.stdin:
        request = json.loads(line)
        try:
            info, pixels = render(vtk, numpy_support, request)
            info = {"ok": True, **info, "nbytes": len(pixels)}
        except Exception as exc:  # the parent always gets an answer
            info, pixels = {"ok": False, "error": f"{type(exc).__name__}: {exc}", "nbytes": 0}, b""
        messages = log.GetOutput()
        info["console"] = [m for m in messages[seen:].splitlines() if m.strip()][:20]
        seen = len(messages)
        answers.write((json.dumps(info) + "\n").encode("utf-8"))
        answers.write(pixels)
        answers.flush()


if __name__ == "__main__":
    main()
