"""How far a pipeline's own truth is from the textbook's: the equation's cost, beside the mode's.

Under a profile (three.js, OpenGL's fixed function …) the approximation line measures a shading mode
against the profile's own equation per pixel with shadows, so that it says what the mode costs and
nothing else. What the profile's equation itself changes — kd/π diffuse, a normalized Blinn-Phong
lobe with Fresnel, another falloff — is this second number: the profile's truth against the textbook
model's truth, both ray-traced with shadows at the scene's sampling.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from shadecheck.validation.comparison.metrics import differences


@dataclass(frozen=True)
class TruthDistance:
    """One pipeline's truth against the textbook truth (beauty, every pixel and channel).

    Attributes
    ----------
    label : str, the pipeline's equation (``threejs-phong``, ``textbook with highlight = blinn-phong``)
    rel_rmse : float or None, RMSE / RMS of the textbook truth (None when the textbook truth is black
        and the two differ)
    rmse, max_abs : float, of the difference
    """

    label: str
    rel_rmse: float | None
    rmse: float
    max_abs: float

    def describe(self) -> str:
        """``threejs-phong truth vs textbook: rel RMSE 0.31``."""
        rel = f"rel RMSE {self.rel_rmse:.3g}" if self.rel_rmse is not None else f"RMSE {self.rmse:.3g}"
        return f"{self.label} truth vs textbook: {rel}"

    def to_dict(self) -> dict:
        return asdict(self)


def truth_distance(truth: np.ndarray, textbook: np.ndarray, label: str) -> TruthDistance:
    """The distance of ``truth`` ((H, W, 3) linear beauty of a pipeline's equation) to ``textbook``
    ((H, W, 3), the textbook model's), labelled ``label``.

    The relative RMSE is ‖truth − textbook‖ / ‖textbook‖ over every pixel and channel: the share of
    the textbook image that the equation changes, whatever the scene's brightness.
    """
    d = differences(truth, textbook)
    norm = float(np.sqrt(np.mean(np.square(np.asarray(textbook, np.float64))))) if textbook.size else 0.0
    if norm > 0:
        rel = d.rmse / norm
    else:
        rel = 0.0 if d.rmse == 0 else None
    return TruthDistance(label, rel, d.rmse, d.max_abs)
