"""Images made elsewhere, read into linear float32: OpenEXR, and PNG, JPEG or TIFF of 8 or 16 bits.

An EXR is linear RGB; its ``A`` channel is coverage and per-term layers under this project's
names (``ambient.R`` …, ``depth_cue.R`` …) are read when present. An integer image is sRGB-encoded
unless told it stores linear values; it keeps its integer codes and bit depth, so that a comparison
can allow exactly what the quantization allows (:mod:`shadecheck.validation.comparison.quantization`).
Bad files raise :class:`ImageFileError` with one line naming the file and what was wrong.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shadecheck.shading.image_io import LAYERS, OPTIONAL_LAYERS, RenderImage, read_exr_channels, srgb_decode

INTEGER_FORMATS = {".png": "png", ".jpg": "jpeg", ".jpeg": "jpeg", ".tif": "tiff", ".tiff": "tiff"}
ENCODINGS = ("srgb", "linear")


class ImageFileError(ValueError):
    """An image that cannot be read or is not what a comparison needs; the message is one line."""


@dataclass
class ImageFile:
    """One image file read for a comparison.

    Attributes
    ----------
    image : RenderImage, linear float32 (term layers zero unless ``has_layers``)
    alpha : (H, W) float32 or None, coverage when the file has it
    has_layers : bool, the file has this project's term layers
    metadata : dict, an EXR's ``shadecheck`` header (else {})
    codes : (H, W, 3) uint16 or None, the integer codes of an 8- or 16-bit image
    bits : int or None, their bit depth
    encoding : str, ``linear`` or ``srgb`` (how the codes map to values)
    """

    image: RenderImage
    alpha: np.ndarray | None
    has_layers: bool
    metadata: dict = field(default_factory=dict)
    codes: np.ndarray | None = None
    bits: int | None = None
    encoding: str = "linear"
    grey: bool = False  # one value per pixel (grey PNG, or an EXR with only Y), copied to R, G and B


def read_image(path: str | Path, encoding: str = "srgb") -> ImageFile:
    """Read ``path`` (EXR, PNG, JPEG, TIFF); ``encoding`` says how an integer image's codes map to values.

    Raises
    ------
    ImageFileError
        Missing or unreadable file, an unknown format, or no RGB (or grey) channels.
    """
    path = Path(path)
    if encoding not in ENCODINGS:
        raise ImageFileError(f"{path}: encoding: expected one of {', '.join(ENCODINGS)}, got {encoding!r}")
    if not path.is_file():
        raise ImageFileError(f"{path}: no such image file")
    suffix = path.suffix.lower()
    if suffix == ".exr":
        return _read_exr(path)
    if suffix not in INTEGER_FORMATS:
        raise ImageFileError(f"{path}: expected an .exr, .png, .jpg, .jpeg, .tif or .tiff image")
    try:
        pixels, bits = _read_integer(path, INTEGER_FORMATS[suffix])
    except ImageFileError:
        raise
    except Exception as exc:  # each library raises its own kinds for corrupt files
        raise ImageFileError(f"{path}: cannot read it as {INTEGER_FORMATS[suffix].upper()}: "
                             f"{type(exc).__name__}: {exc}".replace("\n", " ")) from None
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    channels = pixels.shape[-1]
    if channels in (1, 2):  # grey (and alpha): the same value in R, G and B
        rgb, alpha = np.repeat(pixels[..., :1], 3, axis=-1), pixels[..., 1] if channels == 2 else None
    elif channels in (3, 4):
        rgb, alpha = pixels[..., :3], pixels[..., 3] if channels == 4 else None
    else:
        raise ImageFileError(f"{path}: expected grey, grey + alpha, RGB or RGBA, found {channels} channels")
    scale = float((1 << bits) - 1)
    values = rgb.astype(np.float64) / scale
    linear = srgb_decode(values) if encoding == "srgb" else values
    image = _bare(linear.astype(np.float32), None if alpha is None else (alpha / scale).astype(np.float32))
    return ImageFile(image, image.alpha if alpha is not None else None, False, {},
                     rgb.astype(np.uint16), bits, encoding, channels in (1, 2))


def _read_integer(path: Path, kind: str) -> tuple[np.ndarray, int]:
    """(H, W[, C]) integer pixels and their bit depth."""
    if kind == "png":  # pypng: 16-bit RGB too (Pillow reads those as 8 bits)
        import png

        width, height, rows, info = png.Reader(filename=str(path)).asDirect()
        pixels = np.vstack([np.asarray(r, np.uint16) for r in rows]).reshape(height, width, info["planes"])
        return pixels, int(info["bitdepth"])
    if kind == "tiff":
        import tifffile

        pixels = tifffile.imread(str(path))
        if pixels.dtype == np.uint8:
            return pixels, 8
        if pixels.dtype == np.uint16:
            return pixels, 16
        raise ImageFileError(f"{path}: expected an 8- or 16-bit integer TIFF, found {pixels.dtype} "
                             "(write float images as EXR)")
    from PIL import Image

    with Image.open(path) as im:
        if im.mode not in ("L", "LA", "RGB", "RGBA"):
            im = im.convert("RGBA" if "A" in im.getbands() else "RGB")
        return np.asarray(im), 8


def _bare(rgb: np.ndarray, alpha: np.ndarray | None) -> RenderImage:
    zeros = np.zeros_like(rgb)
    return RenderImage(rgb, zeros, zeros.copy(), zeros.copy(),
                       alpha if alpha is not None else np.ones(rgb.shape[:2], np.float32))


def _check_finite(path: Path, ch: dict[str, np.ndarray]) -> None:
    """NaN or inf in the beauty, a term layer or A is bad input (a comparison would be meaningless, and
    NaN compares as "no difference"): one line naming the file and the layer. ``edge_distance`` is
    ``inf`` by design where no edge is."""
    layers = {"beauty": [c for c in ("R", "G", "B", "Y") if c in ch], "A": ["A"] if "A" in ch else []}
    for n in LAYERS + OPTIONAL_LAYERS:
        layers[n] = [f"{n}.{c}" for c in "RGB" if f"{n}.{c}" in ch]
    for layer, names in layers.items():
        for name in names:
            bad = int(np.count_nonzero(~np.isfinite(ch[name])))
            if bad:
                raise ImageFileError(f"{path}: layer {layer} (channel {name}): {bad} pixel"
                                     f"{'s are' if bad > 1 else ' is'} NaN or inf (expected finite values)")


def _read_exr(path: Path) -> ImageFile:
    try:
        ch, metadata = read_exr_channels(path)
    except Exception as exc:  # OpenEXR raises plain exceptions for missing or corrupt files
        text = " ".join(str(exc).split())
        text = text[len(f"{path}: "):] if text.startswith(f"{path}: ") else text
        raise ImageFileError(f"{path}: cannot read it as OpenEXR: {text}") from None
    from shadecheck.scenes.errors import SceneError
    from shadecheck.validation.comparison.image_header import check_header

    try:
        metadata = check_header(path, metadata)  # what the image says of itself, checked before it is trusted
    except SceneError as exc:
        raise ImageFileError(str(exc)) from None
    if all(k in ch for k in "RGB"):
        beauty = np.stack([ch[c] for c in "RGB"], axis=-1)
    elif "Y" in ch:
        beauty = np.repeat(ch["Y"][..., None], 3, axis=-1)
    else:
        raise ImageFileError(f"{path}: expected R, G, B (or Y) channels, found {', '.join(sorted(ch)) or 'none'}")
    _check_finite(path, ch)
    names = [n for n in LAYERS + OPTIONAL_LAYERS if all(f"{n}.{c}" in ch for c in "RGB")]
    layers = {n: np.stack([ch[f"{n}.{c}"] for c in "RGB"], axis=-1) for n in names}
    alpha = ch.get("A")
    image = _bare(beauty, alpha)
    for n, v in layers.items():
        setattr(image, n, v)
    image.edge_distance = ch.get("edge_distance")
    has_layers = all(n in layers for n in LAYERS)
    return ImageFile(image, alpha, has_layers, metadata, grey=not all(k in ch for k in "RGB"))
