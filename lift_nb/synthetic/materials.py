"""Materials and the reflectance model: Lambert diffuse + GGX (Trowbridge-Reitz) microfacet specular
with Schlick Fresnel and height-correlated Smith visibility, an optional clear coat, and the split-sum
approximation for environment reflections. The shading itself runs in kernels.py (numba); `ggx_d` and
`smith_visibility` here are its numpy references, checked by the tests.

Roughness is perceptual (α = roughness²). Dielectric F0 = 0.08·specular (0.5 → 0.04); metals take
F0 = 0.3 + 0.7·albedo (coloured, never darker than 30 %, like foil or metallic paint). All functions work on (n,) / (n, 3) float32 arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Material:
    """Surface reflectance parameters.

    Attributes:
        name: for listings.
        roughness: perceptual roughness in [0.02, 1] of the base layer.
        metallic: 0 = dielectric (coloured diffuse + white specular), 1 = metal (coloured specular).
        specular: dielectric reflectance at normal incidence, F0 = 0.08·specular.
        clearcoat: weight of a clear varnish layer (F0 0.04) on top, 0..1.
        clearcoat_roughness: its roughness.
        ir_reflectance: diffuse reflectance in the near infrared relative to visible luminance.
    """

    name: str
    roughness: float
    metallic: float = 0.0
    specular: float = 0.5
    clearcoat: float = 0.0
    clearcoat_roughness: float = 0.05
    ir_reflectance: float = 1.0

    @property
    def mirror_like(self) -> bool:
        """Whether reflections are sharp enough to ray trace (instead of the blurred environment)."""
        return self.roughness < 0.25 or (self.clearcoat > 0 and self.clearcoat_roughness < 0.25)


MATERIALS = {
    # Matte cardboard / paint: wide, weak highlight.
    "diffuse": Material("diffuse", roughness=0.75, specular=0.4),
    # Glazed ceramic / lacquer: diffuse body under a sharp clear coat.
    "glossy": Material("glossy", roughness=0.4, specular=0.5, clearcoat=1.0, clearcoat_roughness=0.07),
    # Metallic foil / chrome-like paint: mostly specular, mirror-like.
    "shiny": Material("shiny", roughness=0.12, metallic=0.9, clearcoat=0.6, clearcoat_roughness=0.04),
    "rubber": Material("rubber", roughness=0.9, specular=0.3),
    "glass": Material("glass", roughness=0.05, specular=0.6, clearcoat=1.0, clearcoat_roughness=0.03),
    "chrome": Material("chrome", roughness=0.08, metallic=1.0),
    "plastic": Material("plastic", roughness=0.35, specular=0.5),
    "wood": Material("wood", roughness=0.55, specular=0.45, clearcoat=0.35, clearcoat_roughness=0.3),
    "paper": Material("paper", roughness=0.85, specular=0.3),
}

OBJECT_MATERIALS = ("diffuse", "glossy", "shiny")


def ggx_d(n_dot_h: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """GGX normal distribution D(h) = α² / (π ((n·h)² (α² − 1) + 1)²)."""
    a2 = alpha * alpha
    d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0
    return a2 / (np.pi * d * d + 1e-12)


def smith_visibility(n_dot_v: np.ndarray, n_dot_l: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Height-correlated Smith term already divided by 4 (n·l)(n·v)."""
    a2 = alpha * alpha
    gv = n_dot_l * np.sqrt(n_dot_v * n_dot_v * (1 - a2) + a2)
    gl = n_dot_v * np.sqrt(n_dot_l * n_dot_l * (1 - a2) + a2)
    return 0.5 / (gv + gl + 1e-7)


