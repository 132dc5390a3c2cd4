"""The `Gaussians` container: one set of 3D Gaussian splats as plain torch tensors."""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

from ..errors import LiftDataError
from .sh import MAX_SH_DEGREE, num_sh_bases, rgb_to_sh_dc, sh_degree_from_bases

PARAMETER_NAMES = ("means", "quats", "log_scales", "opacity_logits", "sh")


@dataclass(repr=False)
class Gaussians:
    """N Gaussian splats in the centre-camera frame (docs/conventions.md, "Gaussians and SH").

    Every field is a torch tensor that can be an optimisable leaf (see :meth:`requires_grad_`
    and :meth:`parameters`). Values are stored pre-activation, as in 3DGS PLY files.

    Attributes:
        means: (N, 3) centres, metres, centre-camera frame.
        quats: (N, 4) rotations (w, x, y, z); need not be unit (normalised where used).
        log_scales: (N, 3) natural log of the standard deviations along the Gaussian's axes, metres.
        opacity_logits: (N,) logits; opacity = sigmoid(logit).
        sh: (N, (L + 1)², 3) real-SH colour coefficients, L ≤ 3, 3DGS convention.
    """

    means: torch.Tensor
    quats: torch.Tensor
    log_scales: torch.Tensor
    opacity_logits: torch.Tensor
    sh: torch.Tensor

    def __post_init__(self) -> None:
        self.validate_shapes()

    # ---- shape facts -------------------------------------------------------------------
    def validate_shapes(self) -> None:
        """Raise LiftDataError naming the field whose shape disagrees with the others."""
        for f in fields(self):
            if not isinstance(getattr(self, f.name), torch.Tensor):
                raise LiftDataError(f"Gaussians.{f.name} must be a torch.Tensor, got {type(getattr(self, f.name))}")
        n = self.means.shape[0] if self.means.ndim == 2 else -1
        expected = {
            "means": (n, 3),
            "quats": (n, 4),
            "log_scales": (n, 3),
            "opacity_logits": (n,),
        }
        for name, shape in expected.items():
            got = tuple(getattr(self, name).shape)
            if n < 0 or got != shape:
                raise LiftDataError(f"Gaussians.{name} must have shape {shape if n >= 0 else '(N, 3)'}, got {got}")
        sh = self.sh
        if sh.ndim != 3 or sh.shape[0] != n or sh.shape[2] != 3:
            raise LiftDataError(f"Gaussians.sh must have shape (N={n}, (L+1)², 3), got {tuple(sh.shape)}")
        if sh.shape[1] not in tuple(num_sh_bases(d) for d in range(MAX_SH_DEGREE + 1)):
            raise LiftDataError(
                f"Gaussians.sh holds {sh.shape[1]} coefficients per Gaussian; must be (L+1)² for L ≤ 3"
            )
        devices = {getattr(self, f.name).device for f in fields(self)}
        dtypes = {getattr(self, f.name).dtype for f in fields(self)}
        if len(devices) > 1 or len(dtypes) > 1:
            raise LiftDataError(f"Gaussians fields must share one device and dtype, got {devices} / {dtypes}")
        if not self.means.is_floating_point():
            raise LiftDataError(f"Gaussians fields must be floating point, got {self.means.dtype}")

    def check_finite(self) -> None:
        """Raise LiftDataError naming the first field with NaN or infinite values."""
        for f in fields(self):
            if not bool(torch.isfinite(getattr(self, f.name)).all()):
                raise LiftDataError(f"Gaussians.{f.name} contains NaN or infinite values")

    def __len__(self) -> int:
        return int(self.means.shape[0])

    def __repr__(self) -> str:
        grad = ", requires_grad" if any(getattr(self, f.name).requires_grad for f in fields(self)) else ""
        return f"Gaussians(N={len(self)}, sh_degree={self.sh_degree}, {self.dtype}, {self.device}{grad})"

    @property
    def sh_degree(self) -> int:
        """Highest SH degree the coefficients hold (0..3)."""
        return sh_degree_from_bases(self.sh.shape[1])

    @property
    def device(self) -> torch.device:
        return self.means.device

    @property
    def dtype(self) -> torch.dtype:
        return self.means.dtype

    # ---- activations -------------------------------------------------------------------
    @property
    def opacities(self) -> torch.Tensor:
        """(N,) opacities in (0, 1)."""
        return torch.sigmoid(self.opacity_logits)

    @property
    def scales(self) -> torch.Tensor:
        """(N, 3) standard deviations, metres."""
        return torch.exp(self.log_scales)

    # ---- tensor plumbing ---------------------------------------------------------------
    def _map(self, fn) -> "Gaussians":
        return Gaussians(**{f.name: fn(getattr(self, f.name)) for f in fields(self)})

    def to(self, device=None, dtype=None) -> "Gaussians":
        return self._map(lambda t: t.to(device=device, dtype=dtype))

    def detach(self) -> "Gaussians":
        return self._map(lambda t: t.detach())

    def clone(self) -> "Gaussians":
        return self._map(lambda t: t.clone())

    def __getitem__(self, index) -> "Gaussians":
        """Subset by a (N,) bool mask, an index tensor or a slice."""
        return self._map(lambda t: t[index])

    def requires_grad_(self, flag: bool = True) -> "Gaussians":
        """Make every field a leaf that records gradients (in place); returns self."""
        for f in fields(self):
            t = getattr(self, f.name)
            if t.grad_fn is not None:
                t = t.detach()
                setattr(self, f.name, t)
            t.requires_grad_(flag)
        return self

    def parameters(self) -> dict[str, torch.Tensor]:
        """Fields by name, e.g. for optimiser parameter groups: {name: tensor}."""
        return {name: getattr(self, name) for name in PARAMETER_NAMES}

    def with_sh_degree(self, degree: int) -> "Gaussians":
        """Copy whose SH holds exactly `degree` (higher coefficients dropped, missing ones zero)."""
        if not 0 <= degree <= MAX_SH_DEGREE:
            raise LiftDataError(f"sh degree must be in 0..{MAX_SH_DEGREE}, got {degree}")
        k = num_sh_bases(degree)
        sh = self.sh[:, :k]
        if sh.shape[1] < k:
            pad = sh.new_zeros(len(self), k - sh.shape[1], 3)
            sh = torch.cat([sh, pad], dim=1)
        return Gaussians(self.means, self.quats, self.log_scales, self.opacity_logits, sh)

    @staticmethod
    def cat(parts: "list[Gaussians]") -> "Gaussians":
        """Union of Gaussian sets (differentiable); SH degrees are padded to the highest one."""
        if not parts:
            raise LiftDataError("Gaussians.cat needs at least one set")
        degree = max(p.sh_degree for p in parts)
        parts = [p.with_sh_degree(degree) for p in parts]
        return Gaussians(**{f.name: torch.cat([getattr(p, f.name) for p in parts], 0) for f in fields(Gaussians)})

    # ---- construction ------------------------------------------------------------------
    @staticmethod
    def empty(sh_degree: int = 3, dtype=torch.float32, device=None) -> "Gaussians":
        """A set with N = 0."""
        return Gaussians.from_points(torch.zeros(0, 3, dtype=dtype, device=device), sh_degree=sh_degree)

    @staticmethod
    def from_points(
        means: torch.Tensor,
        rgb: torch.Tensor | None = None,
        scale: float | torch.Tensor = 0.002,
        opacity: float | torch.Tensor = 0.5,
        sh_degree: int = 3,
    ) -> "Gaussians":
        """Isotropic Gaussians at points, with DC colour `rgb` and zero higher SH.

        Args:
            means: (N, 3) metres, centre-camera frame.
            rgb: (N, 3) colours in [0, 1]; default mid grey.
            scale: standard deviation in metres, a number or (N,) / (N, 3).
            opacity: in (0, 1), a number or (N,).
            sh_degree: degree of the SH the set holds.

        Returns:
            Gaussians with identity rotations, in the dtype and device of `means`.
        """
        means = torch.as_tensor(means)
        if means.ndim != 2 or means.shape[1] != 3:
            raise LiftDataError(f"means must have shape (N, 3), got {tuple(means.shape)}")
        if not means.is_floating_point():
            means = means.float()
        n, kw = means.shape[0], dict(dtype=means.dtype, device=means.device)
        quats = torch.zeros(n, 4, **kw)
        quats[:, 0] = 1.0
        scale = torch.as_tensor(scale, **kw)
        scale = scale[:, None] if scale.ndim == 1 else scale
        log_scales = torch.log(scale).expand(n, 3).clone()
        opacity = torch.as_tensor(opacity, **kw).clamp(1e-6, 1 - 1e-6)
        opacity_logits = torch.logit(opacity).expand(n).clone()
        sh = torch.zeros(n, num_sh_bases(sh_degree), 3, **kw)
        if rgb is not None:
            rgb = torch.as_tensor(rgb, **kw)
            if rgb.shape != (n, 3):
                raise LiftDataError(f"rgb must have shape ({n}, 3), got {tuple(rgb.shape)}")
            sh[:, 0] = rgb_to_sh_dc(rgb)
        return Gaussians(means, quats, log_scales, opacity_logits, sh)
