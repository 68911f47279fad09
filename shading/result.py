"""The result of one render, whichever engine made it, and how it is saved."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from shadecheck.shading.image_io import RenderImage, write_exr, write_png

# Stats that describe how a run went (wall-clock seconds, thread count), not the image.
VOLATILE_STATS = ("seconds", "threads")


@dataclass
class RenderResult:
    """An image with the plan that made it, the stats that prove it and its timings.

    Attributes
    ----------
    scene : str, the scene name
    scene_hash : str, SHA-256 of the scene file and its meshes
    engine : str, ``raytrace``, ``raster``, ``gl`` or ``mitsuba``
    image : RenderImage
    plan : dict, :meth:`shading.plan.RenderPlan.to_dict`
    stats : dict, counts (``primary_rays``, ``shadow_rays``, ...) and per-stage ``seconds``
    settings : dict, everything besides the scene that determines the pixels
    seconds : float, wall-clock time of the render
    notes : list of str, what was repaired, approximated or forced
    has_layers : bool, False when only the beauty is meaningful (an engine without term layers)
    quantization : (codes, bits, encoding) or None, when the image came from an 8- or 16-bit file
    """

    scene: str
    scene_hash: str
    engine: str
    image: RenderImage
    plan: dict
    stats: dict
    settings: dict
    seconds: float
    notes: list[str] = field(default_factory=list)
    has_layers: bool = True
    quantization: tuple | None = field(default=None, repr=False)

    def metadata(self) -> dict:
        """What goes into the EXR header: enough to tell a stale reference."""
        meta = {
            "scene": self.scene,
            "scene_hash": self.scene_hash,
            "engine": self.engine,
            "settings": self.settings,
            "plan": self.plan,
            "stats": self.stats,
        }
        if not self.has_layers:
            meta["layers"] = False
        return meta

    def header_metadata(self) -> dict:
        """:meth:`metadata` less what measures the run rather than the image (timings, thread
        count), so the same scene and settings give byte-identical EXR files."""
        meta = self.metadata()
        meta["stats"] = {k: v for k, v in self.stats.items() if k not in VOLATILE_STATS}
        return meta

    def save(self, path: str | Path) -> dict:
        """Write an EXR (all layers, HDR) or, for ``.png``, a clamped sRGB preview of the beauty.

        Returns
        -------
        dict
            ``{"output": str}`` plus ``"overflow_pixels"`` for PNG.
        """
        path = Path(path)
        if path.suffix.lower() == ".png":
            overflow = write_png(path, self.image.beauty)
            self.stats["overflow_pixels"] = overflow
            return {"output": str(path), "overflow_pixels": overflow}
        write_exr(path, self.image, self.header_metadata())
        return {"output": str(path)}
