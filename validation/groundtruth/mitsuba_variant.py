"""Which Mitsuba 3 variant this machine can run: ``llvm_ad_rgb`` when it works, else ``scalar_rgb``.

drjit's LLVM backend can abort the whole process on some kernels with an unsuitable LLVM
(Debian's LLVM 15 does so on area emitters, while a point-light scene still renders), so
the LLVM variant is first tried in a subprocess that renders a tiny scene with a rectangle
area emitter over a diffuse floor. drjit caches compiled kernels under the user's home and
a warm cache would hide a bad LLVM, so the probe runs with ``HOME`` pointed at an empty
temporary folder. The decision is made once per process.

``SHADECHECK_MITSUBA_VARIANT=<variant>`` skips the probe and uses that variant (e.g.
``scalar_rgb`` to exercise the fallback path).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

PREFERRED = "llvm_ad_rgb"
FALLBACK = "scalar_rgb"
ENV_VARIANT = "SHADECHECK_MITSUBA_VARIANT"
PROBE_TIMEOUT_S = 120.0

# Rendered by the probe subprocess: a 0.5×0.5 area light 1 above a diffuse floor, seen from
# from the side. Exit 0 only if the floor under the light is lit (an empty image is a failure too).
PROBE_SCRIPT = r"""
import sys
import mitsuba as mi
mi.set_variant(sys.argv[1])
scene = mi.load_dict({
    "type": "scene",
    "integrator": {"type": "direct"},
    "sensor": {"type": "perspective", "fov": 60, "fov_axis": "y",
               "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0.8, 2.5], target=[0, 0, 0], up=[0, 1, 0]),
               "sampler": {"type": "multijitter", "sample_count": 4},
               "film": {"type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "box"},
                        "pixel_format": "rgb"}},
    "floor": {"type": "rectangle", "bsdf": {"type": "twosided", "bsdf": {"type": "diffuse"}},
              "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(2)},
    "light": {"type": "rectangle", "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 5.0}},
              "to_world": mi.ScalarTransform4f().translate([0, 1, 0]).rotate([1, 0, 0], 90).scale(0.25)},
})
import numpy as np
image = np.asarray(mi.render(scene, spp=4))
ok = np.isfinite(image).all() and image[4, 4].mean() > 0.05
print("probe-value", float(image[4, 4].mean()))
sys.exit(0 if ok else 3)
"""


@dataclass(frozen=True)
class VariantChoice:
    """The variant in use and why: ``notes`` is shown with every result that used it."""

    variant: str
    probe_ok: bool
    detail: str
    notes: tuple[str, ...] = ()


def probe_variant(variant: str = PREFERRED, script: str = PROBE_SCRIPT,
                  timeout: float = PROBE_TIMEOUT_S) -> tuple[bool, str]:
    """Render the probe scene with ``variant`` in a subprocess with an empty kernel cache.

    Returns
    -------
    (ok, detail) : the subprocess exited 0 with a lit floor; ``detail`` says what happened
    """
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="shadecheck-drjit-home-") as home:
        env = dict(os.environ, HOME=home, XDG_CACHE_HOME=os.path.join(home, ".cache"))
        try:
            proc = subprocess.run([sys.executable, "-c", script, variant], env=env, capture_output=True,
                                  text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return False, f"{variant}: probe render did not finish in {timeout:.0f} s"
    seconds = time.perf_counter() - start
    if proc.returncode == 0:
        return True, f"{variant}: probe render with a rectangle area emitter succeeded in {seconds:.1f} s"
    if proc.returncode < 0:
        import signal

        try:
            why = f"killed by {signal.Signals(-proc.returncode).name}"
        except ValueError:
            why = f"killed by signal {-proc.returncode}"
    else:
        why = f"exit status {proc.returncode}"
    tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [""]
    return False, f"{variant}: probe render failed ({why}) {tail[0][:200]}".rstrip()


def decide(forced: str | None, probe=probe_variant) -> VariantChoice:
    """Pick the variant: ``forced`` if given, else ``PREFERRED`` if its probe passes, else the fallback."""
    if forced:
        return VariantChoice(forced, forced == PREFERRED, f"{forced} forced by {ENV_VARIANT}",
                             (f"Mitsuba variant {forced} forced by {ENV_VARIANT}",))
    ok, detail = probe(PREFERRED)
    if ok:
        return VariantChoice(PREFERRED, True, detail)
    return VariantChoice(FALLBACK, False, detail,
                         (f"Mitsuba fell back to {FALLBACK} (slower): {detail}",))


_CHOICE: VariantChoice | None = None


def choose_variant() -> VariantChoice:
    """The variant for this process (probed on first use, then cached), set active in Mitsuba.

    Raises
    ------
    ImportError
        Mitsuba is not installed.
    """
    global _CHOICE
    import mitsuba as mi

    if _CHOICE is None:
        choice = decide(os.environ.get(ENV_VARIANT) or None)
        if choice.variant not in mi.variants():
            raise ImportError(f"Mitsuba variant {choice.variant} is not available "
                              f"(this build has: {', '.join(mi.variants())})")
        _CHOICE = choice
    if mi.variant() != _CHOICE.variant:
        mi.set_variant(_CHOICE.variant)
    log_to_stderr(mi)
    return _CHOICE


_LOG_ROUTED = False
_APPENDERS: list = []


def log_to_stderr(mi) -> None:
    """Send Mitsuba's log (its coloured ``WARN`` lines) to stderr, once per process: its default appender writes
    to stdout, where ``crosscheck --json`` and ``validate --json`` print their one JSON object."""
    global _LOG_ROUTED
    if _LOG_ROUTED:
        return

    class Stderr(mi.Appender):
        def append(self, level, text):
            if level >= mi.LogLevel.Warn:  # what Mitsuba would show by default; no info lines
                sys.stderr.write(f"mitsuba: {text.rstrip()}\n")

        def log_progress(self, progress, name, formatted, eta, ptr=None):
            pass  # Mitsuba's progress bar: the command's own bar is the one shown

    logger = mi.logger() if hasattr(mi, "logger") else mi.Thread.thread().logger()
    logger.clear_appenders()
    _APPENDERS.append(Stderr())  # held here too: the logger's reference alone must not be the last
    logger.add_appender(_APPENDERS[-1])
    _LOG_ROUTED = True


def probe() -> tuple[bool, str]:
    """For ``shadecheck doctor``: whether Mitsuba renders here and with which variant."""
    try:
        import mitsuba as mi
    except ImportError as exc:
        return False, f"mitsuba is not installed ({exc})"
    choice = choose_variant()
    fallback = "" if choice.probe_ok or choice.variant != FALLBACK else " — using the fallback"
    return True, f"mitsuba {mi.__version__}, variant {choice.variant}: {choice.detail}{fallback}"
