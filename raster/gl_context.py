"""The headless OpenGL context of the ``gl`` engine: created once per process, probed by ``doctor``.

The context comes from EGL (``moderngl.create_standalone_context(backend='egl')``): Mesa's
llvmpipe on a machine without a GPU, the GPU's own driver otherwise. The EGL device is chosen
with ``GLCONTEXT_DEVICE_INDEX`` (glcontext's own variable; default 0).

Two entry points moderngl does not wrap are loaded through ``eglGetProcAddress``:
``glClipControl`` (depth range [0, 1] instead of [−1, 1], so that a reversed float32 depth
buffer keeps its precision) and ``glRenderbufferStorage`` (moderngl only allocates 24-bit
fixed-point depth; the renderer re-allocates its depth buffer as ``GL_DEPTH_COMPONENT32F``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading
from dataclasses import dataclass, field
from typing import Callable

# OpenGL 4.3: shader storage buffers (1,000 lights, per-face data), gl_PrimitiveID in the
# fragment shader, double precision (the area-light lattice wrap must match numpy's float64).
REQUIRED_VERSION = 430

GL_RENDERBUFFER = 0x8D41
GL_DEPTH_COMPONENT32F = 0x8CAC
GL_LOWER_LEFT = 0x8CA1
GL_ZERO_TO_ONE = 0x935F

_U = ctypes.c_uint
_I = ctypes.c_int


@dataclass
class GLContext:
    """The process's OpenGL context with what the renderer needs to know about it.

    Attributes
    ----------
    ctx : moderngl.Context
    renderer, version, vendor : str, the driver's GL_RENDERER, GL_VERSION and GL_VENDOR
    subpixel_bits : int, GL_SUBPIXEL_BITS: vertices snap to 1/2**bits of a pixel
    max_size : int, the largest framebuffer side the driver accepts
    clip_control : callable(origin, depth_mode), ``glClipControl``
    bind_renderbuffer, renderbuffer_storage : callables, raw ``glBindRenderbuffer`` / ``glRenderbufferStorage``
    lock : threading.RLock, held while one render uses the context (moderngl is not thread-safe)
    """

    ctx: object
    renderer: str
    version: str
    vendor: str
    subpixel_bits: int
    max_size: int
    clip_control: Callable
    bind_renderbuffer: Callable
    renderbuffer_storage: Callable
    lock: threading.RLock = field(default_factory=threading.RLock)

    def describe(self) -> str:
        return f"{self.renderer}; OpenGL {self.version}; {self.vendor}"


class ContextError(RuntimeError):
    """Why no usable OpenGL context could be created here."""


class PerProcess:
    """One object per process, made by ``create()`` on first use (a forked child makes its own).

    A :class:`ContextError` from ``create`` is remembered, so later calls fail at once with the
    same reason instead of trying (and waiting for a driver) again. Thread-safe.
    """

    def __init__(self, create: Callable[[], object]):
        self._create = create
        self._lock = threading.Lock()
        self._cached: tuple[int, object, str | None] | None = None  # (pid, object or None, failure reason)

    def get(self):
        with self._lock:
            pid = os.getpid()
            if self._cached is None or self._cached[0] != pid:
                try:
                    self._cached = (pid, self._create(), None)
                except ContextError as exc:
                    self._cached = (pid, None, str(exc))
            _, made, reason = self._cached
        if made is None:
            raise ContextError(reason)
        return made


def _egl_library() -> ctypes.CDLL:
    name = os.environ.get("GLCONTEXT_LINUX_LIBEGL") or ctypes.util.find_library("EGL")
    if not name:
        raise ContextError("libEGL not found (install libegl1 plus a driver: the GPU's, or "
                           "libegl-mesa0 and libgl1-mesa-dri for Mesa's software llvmpipe)")
    try:
        return ctypes.CDLL(name)
    except OSError as exc:
        raise ContextError(f"cannot load {name}: {exc}") from None


def _gl_function(egl: ctypes.CDLL, name: str, *argtypes) -> Callable:
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    address = egl.eglGetProcAddress(name.encode())
    if not address:
        raise ContextError(f"the OpenGL driver has no {name}")
    return ctypes.CFUNCTYPE(None, *argtypes)(address)


def _create() -> GLContext:
    try:
        import moderngl
    except ImportError as exc:
        raise ContextError(f"moderngl is not installed ({exc})") from None
    egl = _egl_library()
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=REQUIRED_VERSION)
    except Exception as exc:  # glcontext raises plain Exception for every EGL failure
        device = os.environ.get("GLCONTEXT_DEVICE_INDEX", "0")
        raise ContextError(f"cannot create an EGL OpenGL {REQUIRED_VERSION // 100}.{REQUIRED_VERSION // 10 % 10} "
                           f"context on EGL device {device} (GLCONTEXT_DEVICE_INDEX): {exc}") from None
    info = ctx.info
    try:
        clip_control = _gl_function(egl, "glClipControl", _U, _U)
        bind = _gl_function(egl, "glBindRenderbuffer", _U, _U)
        storage = _gl_function(egl, "glRenderbufferStorage", _U, _U, _I, _I)
    except ContextError as exc:
        ctx.release()
        raise ContextError(f"{exc} (needs OpenGL 4.5 or ARB_clip_control; driver: "
                           f"{info.get('GL_RENDERER')} {info.get('GL_VERSION')})") from None
    max_size = min(int(info.get("GL_MAX_TEXTURE_SIZE", 0)), int(info.get("GL_MAX_RENDERBUFFER_SIZE", 0)),
                   *(int(v) for v in info.get("GL_MAX_VIEWPORT_DIMS", (1 << 30,))))
    return GLContext(
        ctx=ctx, renderer=str(info.get("GL_RENDERER", "?")), version=str(info.get("GL_VERSION", "?")),
        vendor=str(info.get("GL_VENDOR", "?")), subpixel_bits=int(info.get("GL_SUBPIXEL_BITS", 4)),
        max_size=max_size, clip_control=clip_control, bind_renderbuffer=bind, renderbuffer_storage=storage,
    )


def get_context() -> GLContext:
    """The process's context, created on first use (a forked child creates its own).

    Raises
    ------
    ContextError
        With the reason when EGL or a new enough OpenGL is unavailable (remembered, so
        later calls fail at once with the same reason).
    """
    return _context.get()


_context = PerProcess(_create)


def probe() -> tuple[bool, str]:
    """For ``shadecheck doctor``: ``(True, renderer and version)`` or ``(False, why not)``; never raises."""
    try:
        return True, get_context().describe()
    except ContextError as exc:
        return False, str(exc)
    except Exception as exc:  # a probe reports, it does not crash the doctor
        return False, f"{type(exc).__name__}: {exc}"


def subpixel_weights(renderer: str) -> str:
    """The ``subpixel_weights`` convention of a driver, from its GL_RENDERER.

    llvmpipe (measured on Mesa 22.3) decides coverage on its 8-bit fixed-point vertices but sets up
    the attribute interpolation from the float window positions: its values match a model
    reference with exact weights to 2e-5 and differ from one with snapped weights by up to 1e-3
    (lowpoly and spheres at 96 × 72). Other drivers are taken to interpolate from the snapped
    vertices, as SwiftShader and hardware rasterizers do.
    """
    return "exact" if "llvmpipe" in renderer.lower() or "softpipe" in renderer.lower() else "snapped"
