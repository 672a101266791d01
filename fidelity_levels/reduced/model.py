"""The reduced level's model: PCC backbone, calibrated discrete-elastica sag and the learned residual, in torch.

See `fidelity_levels.reduced` for the model's equations.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from torch import nn

from softarm_fem.chamber import chamber_lengths
from softarm_fem.kinematics import PARTS, backbone, backbone_from_lengths
from softarm_fem.sections import section_properties, tangent_modulus
from softarm_fem.spec import CHAMBERS_PER_SEGMENT, NUM_CHAMBERS, ArmSpec

from .config import PHYSICS_PARAMETERS, PhysicsParameters, ReducedConfig


class ResidualMLP(nn.Module):
    """Normalised (pressures, payload) (B, 7) -> normalised tip residual (B, 3)."""

    def __init__(self, hidden: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = NUM_CHAMBERS + 1
        for h in hidden:
            layers += [nn.Linear(width, h), nn.SiLU()]
            width = h
        layers.append(nn.Linear(width, 3))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ReducedModel(nn.Module):
    """The calibrated reduced level (`TorchLevel` protocol, `name = "reduced"`).

    Build one with `fit_reduced` or `ReducedModel.load`; a fresh `ReducedModel(spec)` is the nominal physics with
    a zero residual.

    Attributes:
        name: "reduced".
        spec: the arm it was calibrated for.
        config: its structure.
    """

    name = "reduced"

    # registered buffers (declared here so that they type as tensors, not `Tensor | Module`)
    element_mass: torch.Tensor
    inv_ei: torch.Tensor
    inv_gj: torch.Tensor
    inv_ea: torch.Tensor
    inv_ga: torch.Tensor
    group: torch.Tensor
    gravity: torch.Tensor
    physics: torch.Tensor
    p_lower: torch.Tensor
    p_span: torch.Tensor
    residual_scale: torch.Tensor
    metadata: dict[str, Any]
    """The artifact's checked metadata.json; set only on a model made by `load`."""

    def __init__(self, spec: ArmSpec, config: ReducedConfig | None = None) -> None:
        super().__init__()
        self.spec = spec
        self.config = config or ReducedConfig()
        cfg = self.config
        # the backbone's point layout is fixed by the spec and the config; build it once on a dummy batch
        bb = backbone(np.zeros((1, NUM_CHAMBERS)), spec, cfg.points_per_arc, cfg.points_per_passive)
        part = bb.part[1:]  # the piece that each element (chord j-1 -> j) belongs to
        rest_len = np.diff(bb.rest_arclength)
        names = [PARTS[k] for k in part]
        mass = np.zeros(len(part))
        inv_ei = np.zeros(len(part))
        inv_gj = np.zeros(len(part))
        inv_ea = np.zeros(len(part))
        inv_ga = np.zeros(len(part))
        group = np.zeros(len(part), dtype=np.int64)  # 0/1 arcs of module 1/2, 2 passive, 3 rigid connector
        for j, nm in enumerate(names):
            if nm == "connector":
                mass[j] = spec.connector.mass * rest_len[j] / max(spec.connector.length, 1e-300)
                group[j] = 3
                continue
            seg = int(nm[-1]) - 1
            sec = section_properties(spec, seg, "active" if nm.startswith("arc") else "passive")
            mass[j] = sec.mass_per_length * rest_len[j]
            # the arcs' stiffness is rescaled by the actual tangent modulus at run time; store it per unit modulus
            inv_ei[j] = 1.0 / sec.bending_stiffness
            inv_gj[j] = 1.0 / sec.torsional_stiffness
            inv_ea[j] = 1.0 / sec.axial_stiffness
            inv_ga[j] = 1.0 / sec.shear_stiffness
            group[j] = seg if nm.startswith("arc") else 2
        if spec.connector.length == 0.0 and spec.connector.mass > 0:  # a massless-length connector: lump it
            idx = int(np.flatnonzero([nm == "cap_1" for nm in names])[-1])
            mass[idx] += spec.connector.mass
        e0 = tangent_modulus(spec, 1.0)
        self.register_buffer("element_mass", torch.as_tensor(mass))  # (E,) [kg]
        self.register_buffer("inv_ei", torch.as_tensor(inv_ei))  # (E,) [1/(N m^2)] at the rest tangent modulus
        self.register_buffer("inv_gj", torch.as_tensor(inv_gj))  # (E,) [1/(N m^2)]
        self.register_buffer("inv_ea", torch.as_tensor(inv_ea))  # (E,) [1/N] at the rest tangent modulus
        self.register_buffer("inv_ga", torch.as_tensor(inv_ga))  # (E,) [1/N]
        self.register_buffer("group", torch.as_tensor(group))  # (E,)
        self.register_buffer("gravity", torch.as_tensor(np.asarray(spec.mounting.gravity, dtype=float)))  # [m/s^2]
        self.register_buffer("physics", torch.zeros(len(PHYSICS_PARAMETERS), dtype=torch.float64))
        lower, upper = spec.pressure_bounds
        self.register_buffer("p_lower", torch.as_tensor(lower))  # (6,) [Pa]
        self.register_buffer("p_span", torch.as_tensor(np.maximum(upper - lower, 1.0)))  # (6,) [Pa]
        self.register_buffer("residual_scale", torch.zeros(3, dtype=torch.float64))  # (3,) [m]
        self._e0 = e0
        self._mu = spec.material.shear_modulus
        self.mlp = ResidualMLP(cfg.hidden)

    # ------------------------------------------------------------------------------------------------------------
    # protocol
    def tip_position(self, pressures: np.ndarray, payload: np.ndarray) -> np.ndarray:
        """Tip positions (B, 3) [m] for pressures (B, 6) [Pa] within the bounds and payload (B,) [kg]."""
        from softarm_fem.spec import validate_payload

        p = self.spec.validate_pressures(pressures)
        m = validate_payload(payload, len(p))
        device = self.physics.device
        with torch.no_grad():
            out = self.tip_position_torch(
                torch.as_tensor(p, dtype=torch.float64, device=device),
                torch.as_tensor(m, dtype=torch.float64, device=device),
            )
        return out.cpu().numpy()

    def tip_position_torch(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        """Tip positions (B, 3) [m]; dtype and device follow `pressures` (B, 6) [Pa]; payload (B,) [kg]."""
        tip = self.physics_tip_torch(pressures, payload)
        if self.config.residual:
            tip = tip + self.residual_torch(pressures, payload)
        return tip

    def to(self, *args: Any, **kwargs: Any) -> ReducedModel:
        """This model with its parameters and buffers moved (e.g. `model.to("cuda")`)."""
        return super().to(*args, **kwargs)

    # ------------------------------------------------------------------------------------------------------------
    # stages
    def residual_torch(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        """The learned residual (B, 3) [m], in the dtype of `pressures`."""
        dtype = pressures.dtype
        x = self.features(pressures, payload)
        w_dtype = next(self.mlp.parameters()).dtype
        return self.mlp(x.to(w_dtype)).to(dtype) * self.residual_scale.to(dtype)

    def features(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        """The residual network's input (B, 7) [-]: pressures (B, 6) [Pa] mapped from their bounds to [-1, 1] and
        payload (B,) [kg] from [0, `config.payload_scale`] to [-1, 1], in the dtype of `pressures`."""
        dtype = pressures.dtype
        p = (pressures - self.p_lower.to(dtype)) / self.p_span.to(dtype) * 2.0 - 1.0
        m = payload.to(dtype)[:, None] / self.config.payload_scale * 2.0 - 1.0
        return torch.cat([p, m], dim=1)

    def physics_tip_torch(
        self, pressures: torch.Tensor, payload: torch.Tensor, params: torch.Tensor | None = None
    ) -> torch.Tensor:
        """PCC + calibrated elastica sag, tip (B, 3) [m]; `params` overrides the fitted physics parameters."""
        return self._physics(pressures, payload, params, tip_only=True)

    def physics_backbone_torch(
        self, pressures: torch.Tensor, payload: torch.Tensor, params: torch.Tensor | None = None
    ) -> torch.Tensor:
        """PCC + calibrated elastica sag, backbone points (B, N, 3) [m] from the base to the tip."""
        return self._physics(pressures, payload, params, tip_only=False)

    def _physics(
        self, pressures: torch.Tensor, payload: torch.Tensor, params: torch.Tensor | None, tip_only: bool
    ) -> torch.Tensor:
        cfg = self.config
        dtype = pressures.dtype
        theta = PhysicsParameters((self.physics if params is None else params).to(dtype))
        lengths = chamber_lengths(pressures, self.spec)  # (B, 6) [m]
        x0 = backbone_from_lengths(
            lengths, self.spec, cfg.points_per_arc, cfg.points_per_passive
        ).positions  # (B, N, 3)
        # struct-of-arrays: every vector field is three contiguous (B, E) tensors, one per world component, so that
        # the loop below is plain contiguous elementwise work (no strided slices, stacks or tiny matmuls)
        d0 = x0[:, 1:] - x0[:, :-1]
        c0 = [d0[..., i].contiguous() for i in range(3)]  # reference chords [m]
        ds = torch.sqrt(c0[0] * c0[0] + c0[1] * c0[1] + c0[2] * c0[2])  # (B, E) [m] actuated element lengths
        inv_ds = 1.0 / ds
        # module mean stretch -> modulus ratio E_t(1) / (lambda E_t(lambda)) and the calibrated compliance scales
        rest = torch.as_tensor([s.active_length for s in self.spec.segments], dtype=dtype, device=pressures.device)
        lam = lengths.reshape(-1, 2, CHAMBERS_PER_SEGMENT).mean(-1) / rest  # (B, 2)
        modulus_ratio = self._e0 / (self._mu * lam * (1.0 + 3.0 * lam**-4))  # (B, 2)
        ones = torch.ones_like(lam[:, :1])
        scale_arc = torch.exp(theta.log_c_arc + theta.slope_c_arc * (lam - 1.0))  # (B, 2)
        scale_passive = torch.exp(theta["log_c_passive"]) * ones
        scale = torch.cat([scale_arc, scale_passive, 0.0 * ones], dim=1)[:, self.group]  # (B, E)
        ratio = torch.cat([modulus_ratio, ones, 0.0 * ones], dim=1)[:, self.group]  # (B, E), rigid connector: 0
        c_ei = self.inv_ei.to(dtype) * scale * ratio * ds  # (B, E) [1/(N m)] bending
        c_gj = self.inv_gj.to(dtype) * scale * ds  # torsion
        c_ea = self.inv_ea.to(dtype) * torch.exp(theta["log_c_axial"]) * ratio * ds  # [m/N] extension
        c_ga = self.inv_ga.to(dtype) * torch.exp(theta["log_c_shear"]) * (ratio > 0) * ds  # shear
        c_twist, c_stretch = c_gj - c_ei, c_ea - c_ga
        g = [float(v) for v in self.spec.mounting.gravity]  # [m/s^2]
        # every load is a mass times g: loads at the element middles (self-weight, connector) and at the tip
        m_el = torch.exp(theta["log_weight"]) * self.element_mass.to(dtype)  # (E,) [kg]
        m_tip = (payload.to(dtype) + self.spec.tip_mass)[:, None]  # (B, 1) [kg]
        m_after = m_el.sum() - torch.cumsum(m_el, 0)  # (E,) mass on the elements k > j
        carried = m_after + m_tip  # (B, E) [kg] carried through each element's middle
        # the force through an element, for its extension and shear: its own load acts at its middle
        carried_mid = carried + 0.5 * m_el
        force = [carried_mid * gi for gi in g]  # (B, E) each [N]
        force_ga = [f * c_ga for f in force]
        chords = c0
        phi = [torch.zeros_like(ds) for _ in range(3)]
        omega = torch.full_like(ds[:, :1], cfg.relaxation)  # (B, 1) Aitken relaxation factor per sample
        r_prev: list[torch.Tensor] | None = None
        for _ in range(cfg.sag_iterations):
            cum = [torch.cumsum(c, 1) for c in chords]  # element ends, relative to the base
            tip = [c[:, -1:] for c in cum]
            lever = []
            for c, e, x_tip in zip(chords, cum, tip, strict=True):
                xm = e - 0.5 * c  # element middles
                mx = m_el * xm
                # r_j = sum_{k > j} m_k (x_k - x_j) + m_tip (x_tip - x_j): the mass-weighted lever arm [kg m]
                lever.append(
                    torch.addcmul(
                        mx.sum(1, keepdim=True) - torch.cumsum(mx, 1) + m_tip * x_tip, carried, xm, value=-1.0
                    )
                )
            moment = _cross_const(lever, g)  # M_j = r_j x g [N m]
            t = [c * inv_ds for c in chords]
            m_t = (moment[0] * t[0] + moment[1] * t[1] + moment[2] * t[2]) * c_twist
            # r = F(phi) - phi with F(phi) = M c_ei + t (t . M) (c_gj - c_ei)
            r = [torch.addcmul(torch.addcmul(-p, m, c_ei), ti, m_t) for m, ti, p in zip(moment, t, phi, strict=True)]
            # relaxed fixed-point step with Aitken's dynamic relaxation (Irons & Tuck 1969), per sample:
            # omega_k = -omega_{k-1} r_{k-1} . (r_k - r_{k-1}) / |r_k - r_{k-1}|^2
            if r_prev is not None:
                dr = [a - b for a, b in zip(r, r_prev, strict=True)]
                # sum() starts from the int 0, so its inferred type is `Tensor | int`; three terms make it a tensor
                num = cast(torch.Tensor, sum((b * d).sum(1, keepdim=True) for b, d in zip(r_prev, dr, strict=True)))
                den = cast(torch.Tensor, sum((d * d).sum(1, keepdim=True) for d in dr))
                omega = torch.where(den > 0, -omega * num / den.clamp_min(1e-30), omega).clamp(0.05, 1.5)
            phi = [torch.addcmul(p, omega, ri) for p, ri in zip(phi, r, strict=True)]  # phi + omega r
            r_prev = r
            # deformed chords: the reference chords turned by the rotation accumulated up to each element's middle
            rotated = _rotate_soa([torch.cumsum(p, 1) - 0.5 * p for p in phi], c0)
            # extension along the deformed tangent and shear across it, from the force the element carries
            t_new = [c * inv_ds for c in rotated]
            n_ax = (force[0] * t_new[0] + force[1] * t_new[1] + force[2] * t_new[2]) * c_stretch
            chords = [torch.addcmul(c + fg, tn, n_ax) for c, tn, fg in zip(rotated, t_new, force_ga, strict=True)]
        if tip_only:
            return torch.stack([c.sum(1) for c in chords], -1) + x0[:, 0]  # (B, 3)
        x = torch.stack([torch.cumsum(c, 1) for c in chords], -1) + x0[:, :1]  # (B, E, 3)
        return torch.cat([x0[:, :1], x], 1)

    # ------------------------------------------------------------------------------------------------------------
    # named parameters and the artifact (`fidelity_levels.reduced.artifact`)
    @property
    def physics_parameters(self) -> PhysicsParameters:
        """The calibrated physics parameters, by name (a view of the `physics` buffer)."""
        return PhysicsParameters(self.physics)

    def save(self, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
        """Write the artifact directory `path` (weights.pt + metadata.json, each atomically); returns `path`.

        Args:
            path: artifact directory (created).
            metadata: extra entries for metadata.json (dataset manifest hash, fit report, ...).
        """
        from .artifact import save_artifact

        return save_artifact(self, path, metadata)

    @classmethod
    def load(cls, path: str | Path, spec: ArmSpec, map_location: str | torch.device = "cpu") -> ReducedModel:
        """Load an artifact written by `save` for the arm `spec` (see `fidelity_levels.reduced.artifact`).

        Raises:
            FileNotFoundError: no artifact at `path`.
            SoftarmInputError: not a reduced-model artifact of this format, edited, or calibrated for another arm.
            ValueError: the artifact is damaged or incomplete.
        """
        from .artifact import load_artifact

        return load_artifact(cls, path, spec, map_location)


def _cross_const(r: list[torch.Tensor], g: list[float]) -> list[torch.Tensor]:
    """r x g for a field r (three (B, E) tensors) and a constant vector g; zero components of g cost nothing."""

    def term(a: torch.Tensor, ga: float, b: torch.Tensor, gb: float) -> torch.Tensor:
        # a * ga - b * gb
        if ga == 0.0:
            return b * -gb
        if gb == 0.0:
            return a * ga
        return a * ga - b * gb

    return [term(r[1], g[2], r[2], g[1]), term(r[2], g[0], r[0], g[2]), term(r[0], g[1], r[1], g[0])]


def _rotate_soa(k: list[torch.Tensor], v: list[torch.Tensor]) -> list[torch.Tensor]:
    """Rotate the vector field v by the rotation-vector field k (Rodrigues), both as three (B, E) tensors.

    v' = v cos(a) + sinc(a) (k x v) + (1 - cos a)/a^2 (k . v) k, a = |k|; smooth, with finite gradients, at a = 0.
    """
    ang2 = k[0] * k[0] + k[1] * k[1] + k[2] * k[2]
    ang = torch.sqrt(ang2 + 1e-30)  # the offset keeps d|k|/dk finite at k = 0
    sinc = torch.sinc(ang * (1.0 / math.pi))  # sin(a)/a
    half = torch.sinc(ang * (0.5 / math.pi))
    c = 0.5 * half * half  # (1 - cos a)/a^2
    cos = 1.0 - c * ang2
    ckv = c * (k[0] * v[0] + k[1] * v[1] + k[2] * v[2])
    kxv = (k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0])
    return [torch.addcmul(torch.addcmul(vi * cos, sinc, ci), ckv, ki) for vi, ci, ki in zip(v, kxv, k, strict=True)]
