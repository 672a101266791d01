"""The reduced level: a fast model of the FE arm, physics first, calibrated against FE samples.

Model (all batched in torch, CPU or GPU, differentiable in the pressures):

1. **PCC backbone.** The chamber law and the PCC geometry (`softarm_fem.kinematics.backbone`) give the actuated,
   stress-free shape of the arm: points X0 (B, N, 3) from the base to the tip. With gravity and payload off the FE
   model reproduces this shape exactly, so it is the right reference to deform.

2. **Gravity and payload sag: a discrete inextensible elastica.** The backbone is cut into its N-1 chords
   (elements). Dead loads act at the element midpoints (the self-weight `rho A ds` of each element, the connector's
   mass) and at the tip (payload + tip mass). The bending moment carried by element j is the moment of every load
   downstream of it about its midpoint,

       M_j = sum_{k > j} (x_k - x_j) x F_k,

   and the element turns by the rotation vector

       phi_j = ds_j [ c_b,j (M_j - t_j (t_j . M_j)) / EI_j + c_b,j t_j (t_j . M_j) / GJ_j ],

   (linear bending/torsion law, t_j the element tangent). The deformed chords are the reference chords rotated by
   the accumulated rotation Phi_j = sum_{i < j} phi_i + phi_j / 2 (midpoint rule; summing rotation vectors is
   exact for bending in one plane and first-order otherwise), and the points are their running sum from the base.
   Because the moments depend on the deformed geometry, the shape is found by a relaxed fixed-point (Picard)
   iteration, `sag_iterations` times. EI_j uses the wall's tangent modulus `mu (1 + 3 lambda^-4)` at the module's
   mean chamber stretch, as the FE sections do.

   Calibrated parameters (`scipy.optimize.least_squares` on the FE tips, all dimensionless, 0 = nominal):
   per module a log compliance scale and its slope in the mean stretch, `c_b = exp(a + b (lambda - 1))`, a log
   compliance scale of the passive end sections, and a log scale of the distributed self-weight. They absorb what
   the elastica leaves out (shear and axial strain, the end sections' coupling, the discretisation).

3. **Learned residual.** A small MLP on the normalised pressures and payload, trained with Adam on what the
   calibrated physics still misses; its output is scaled by the residual's standard deviation. The tip is
   physics + residual.

The fitted model is saved as one artifact directory: `weights.pt` (a `torch.save` state dict) and
`metadata.json` (arm-spec hash, dataset manifest hash, package versions, seed, normalisation, physics parameters,
fit report, and the SHA-256 of `weights.pt`). Loading uses `torch.load(weights_only=True)`, refuses an artifact
calibrated for another arm, and reports a damaged artifact as such.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from softarm_fem.chamber import chamber_lengths
from softarm_fem.kinematics import PARTS, arc_pose, backbone, bend_state
from softarm_fem.sections import section_properties, tangent_modulus
from softarm_fem.spec import CHAMBERS_PER_SEGMENT, NUM_CHAMBERS, ArmSpec

from .sweep import SweepResult, atomic_write_bytes, atomic_write_json, package_versions

ARTIFACT_FORMAT = 1
_WEIGHTS = "weights.pt"
_METADATA = "metadata.json"

PHYSICS_PARAMETERS = (
    "log_c_arc1",
    "slope_c_arc1",
    "log_c_arc2",
    "slope_c_arc2",
    "log_c_passive",
    "log_weight",
    "log_c_axial",
    "log_c_shear",
)
"""Names of the calibrated physics parameters, in order (all dimensionless; zeros are the nominal model)."""


@dataclass(frozen=True)
class ReducedConfig:
    """Structure of the reduced model and how it is fitted."""

    points_per_arc: int = 6  # [-] backbone points per active arc (the elastica's elements per module)
    points_per_passive: int = 1  # [-] points per passive end section and on the connector
    sag_iterations: int = 5  # [-] fixed-point passes of the elastica (1: small-deflection sag on the PCC shape)
    relaxation: float = 0.5  # [-] initial relaxation of the fixed-point passes (then Aitken-adapted per sample)
    physics_fit_samples: int = 3000  # [-] converged training samples used by least_squares (a random subset)
    hidden: tuple[int, ...] = (96, 96, 96)  # [-] MLP hidden widths
    steps: int = 6000  # [-] Adam steps of the residual MLP
    batch_size: int = 512  # [-] samples per Adam step
    learning_rate: float = 3e-3  # [-] peak learning rate (cosine decay to 2 % of it)
    weight_decay: float = 1e-6  # [-] AdamW weight decay
    validation_fraction: float = 0.1  # [-] of the training samples held back to pick the best MLP weights
    payload_scale: float = 0.4  # [kg] payload normalisation (the training range's upper end)
    seed: int = 0  # [-] subset choice, split, MLP initialisation and batches
    residual: bool = True  # [-] train the learned residual (False: physics only)


@dataclass(frozen=True)
class FitReport:
    """What each stage of the fit bought, on the training data's validation split (errors in m)."""

    n_train: int  # [-] converged samples used for fitting
    n_excluded_failed: int  # [-] non-converged samples excluded from the fit
    pcc_mae: float  # [m] PCC tip error
    nominal_physics_mae: float  # [m] PCC + elastica with nominal parameters
    physics_mae: float  # [m] after least_squares
    residual_mae: float  # [m] after the learned residual (== physics_mae if residual is off)
    physics_seconds: float  # [s]
    residual_seconds: float  # [s]
    physics_parameters: dict[str, float] = field(default_factory=dict)  # fitted values, by name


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

    def to(self, *args: Any, **kwargs: Any) -> ReducedModel:  # type: ignore[override]
        """This model with its parameters and buffers moved (e.g. `model.to("cuda")`)."""
        return super().to(*args, **kwargs)

    # ------------------------------------------------------------------------------------------------------------
    # stages
    def residual_torch(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        """The learned residual (B, 3) [m], in the dtype of `pressures`."""
        dtype = pressures.dtype
        x = self._features(pressures, payload)
        w_dtype = next(self.mlp.parameters()).dtype
        return self.mlp(x.to(w_dtype)).to(dtype) * self.residual_scale.to(dtype)

    def _features(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        dtype = pressures.dtype
        p = (pressures - self.p_lower.to(dtype)) / self.p_span.to(dtype) * 2.0 - 1.0
        m = payload.to(dtype)[:, None] / self.config.payload_scale * 2.0 - 1.0
        return torch.cat([p, m], dim=1)

    def physics_tip_torch(
        self, pressures: torch.Tensor, payload: torch.Tensor, params: torch.Tensor | None = None
    ) -> torch.Tensor:
        """PCC + calibrated elastica sag, tip (B, 3) [m]; `params` overrides the fitted physics parameters."""
        return self.physics_backbone_torch(pressures, payload, params)[:, -1]

    def physics_backbone_torch(
        self, pressures: torch.Tensor, payload: torch.Tensor, params: torch.Tensor | None = None
    ) -> torch.Tensor:
        """PCC + calibrated elastica sag, backbone points (B, N, 3) [m] from the base to the tip."""
        cfg = self.config
        dtype = pressures.dtype
        theta = (self.physics if params is None else params).to(dtype)
        lengths = chamber_lengths(pressures, self.spec)  # (B, 6) [m]
        x0 = pcc_points(lengths, self.spec, cfg.points_per_arc, cfg.points_per_passive)  # (B, N, 3)
        # component-major layout (B, 3, E): sums over components and cross products stay contiguous and cheap
        chords0 = (x0[:, 1:] - x0[:, :-1]).transpose(1, 2).contiguous()  # (B, 3, E) reference chords [m]
        ds = torch.sqrt((chords0 * chords0).sum(1, keepdim=True))  # (B, 1, E) [m] actuated element lengths
        # module mean stretch -> tangent-modulus ratio E_t(1) / E_t(lambda) and the calibrated compliance scales
        rest = torch.as_tensor([s.active_length for s in self.spec.segments], dtype=dtype, device=pressures.device)
        lam = lengths.reshape(-1, 2, CHAMBERS_PER_SEGMENT).mean(-1) / rest  # (B, 2)
        modulus_ratio = self._e0 / (self._mu * (1.0 + 3.0 * lam**-4))  # (B, 2)
        ones = torch.ones_like(lam[:, :1])
        scale_arc = torch.exp(theta[[0, 2]] + theta[[1, 3]] * (lam - 1.0))  # (B, 2)
        scale = torch.cat([scale_arc, torch.exp(theta[4]) * ones, 0.0 * ones], dim=1)[:, self.group]  # (B, E)
        ratio = torch.cat([modulus_ratio, ones, 0.0 * ones], dim=1)[:, self.group]  # (B, E), rigid connector: 0
        c_ei = (self.inv_ei.to(dtype) * scale * ratio)[:, None] * ds  # (B, 1, E) [1/(N m)] bending
        c_gj = (self.inv_gj.to(dtype) * scale)[:, None] * ds  # torsion
        c_ea = (self.inv_ea.to(dtype) * torch.exp(theta[6]) * ratio)[:, None] * ds  # [m/N] extension
        c_ga = (self.inv_ga.to(dtype) * torch.exp(theta[7]) * (ratio > 0))[:, None] * ds  # shear
        g = self.gravity.to(dtype)  # (3,) [m/s^2]
        # every load is a mass times g: loads at the element middles (self-weight, connector) and at the tip
        m_el = torch.exp(theta[5]) * self.element_mass.to(dtype)  # (E,) [kg]
        m_tip = (payload.to(dtype) + self.spec.tip_mass)[:, None, None]  # (B, 1, 1) [kg]
        m_after = m_el.sum() - torch.cumsum(m_el, 0)  # (E,) mass on the elements k > j
        carried = m_after + m_tip  # (B, 1, E) [kg] carried through each element's middle
        # the force through an element, for its extension and shear: its own load acts at its middle
        force = (carried + 0.5 * m_el) * g[None, :, None]  # (B, 3, E) [N]
        force_ga = force * c_ga
        inv_ds = 1.0 / ds
        c_twist = c_gj - c_ei
        c_stretch = c_ea - c_ga
        skew_gt = _skew(g).T.contiguous()  # moment = skew_gt @ lever  <=>  M = r x g
        chords = chords0
        phi = torch.zeros_like(chords0)
        omega = torch.full_like(ds[:, :, :1], cfg.relaxation)  # (B, 1, 1) Aitken relaxation factor per sample
        r_prev = None
        for _ in range(cfg.sag_iterations):
            cum = torch.cumsum(chords, 2)  # (B, 3, E) element ends, relative to the base
            xm = cum - 0.5 * chords  # element middles
            mx = m_el * xm
            mx_after = mx.sum(2, keepdim=True) - torch.cumsum(mx, 2)
            # M_j = sum_{k > j} (x_k - x_j) x m_k g  =  r_j x g, r_j the mass-weighted lever arm [kg m]
            lever = mx_after + m_tip * cum[:, :, -1:] - carried * xm
            moment = skew_gt @ lever  # (B, 3, E) [N m]
            t = chords * inv_ds
            m_t = (moment * t).sum(1, keepdim=True)
            phi_new = moment * c_ei + t * (m_t * c_twist)
            # relaxed fixed-point step with Aitken's dynamic relaxation (Irons & Tuck 1969), per sample:
            # omega_k = -omega_{k-1} r_{k-1} . (r_k - r_{k-1}) / |r_k - r_{k-1}|^2
            r = phi_new - phi
            if r_prev is not None:
                dr = r - r_prev
                num = (r_prev * dr).sum((1, 2), keepdim=True)
                den = (dr * dr).sum((1, 2), keepdim=True)
                omega = torch.where(den > 0, -omega * num / den.clamp_min(1e-300), omega).clamp(0.05, 1.5)
            phi = phi + omega * r
            r_prev = r
            big_phi = torch.cumsum(phi, 2) - 0.5 * phi  # accumulated rotation at each element's middle
            rotated = _rotate(big_phi, chords0)
            # extension along the deformed tangent and shear across it, from the force the element carries
            t_new = rotated * inv_ds
            n_ax = (force * t_new).sum(1, keepdim=True)
            chords = rotated + t_new * (n_ax * c_stretch) + force_ga
        x = torch.cumsum(chords, 2).transpose(1, 2) + x0[:, :1]  # (B, E, 3)
        return torch.cat([x0[:, :1], x], 1)

    # ------------------------------------------------------------------------------------------------------------
    # artifact
    def save(self, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
        """Write the artifact directory `path` (weights.pt + metadata.json, each atomically); returns `path`.

        Args:
            path: artifact directory (created).
            metadata: extra entries for metadata.json (dataset manifest hash, fit report, ...).
        """
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu() for k, v in self.state_dict().items()}
        import io

        buf = io.BytesIO()
        torch.save(state, buf)
        blob = buf.getvalue()
        atomic_write_bytes(path / _WEIGHTS, blob)
        meta = {
            "format": ARTIFACT_FORMAT,
            "level": self.name,
            "spec_hash": self.spec.spec_hash,
            "spec_name": self.spec.name,
            "config": dataclasses.asdict(self.config),
            "versions": package_versions(),
            "seed": self.config.seed,
            "physics_parameters": dict(zip(PHYSICS_PARAMETERS, self.physics.tolist(), strict=True)),
            "normalisation": {
                "pressure_lower_pa": self.p_lower.tolist(),
                "pressure_span_pa": self.p_span.tolist(),
                "payload_scale_kg": self.config.payload_scale,
                "residual_scale_m": self.residual_scale.tolist(),
            },
            "weights_sha256": hashlib.sha256(blob).hexdigest(),
            "created_unix": time.time(),
            **(metadata or {}),
        }
        atomic_write_json(path / _METADATA, meta)  # last: its weights hash names the weights written above
        return path

    @classmethod
    def load(cls, path: str | Path, spec: ArmSpec, map_location: str | torch.device = "cpu") -> ReducedModel:
        """Load an artifact written by `save` for the arm `spec`.

        Raises:
            FileNotFoundError: no artifact at `path`.
            ValueError: the artifact was calibrated for another arm (names both), or it is damaged/incomplete.
        """
        path = Path(path)
        meta_path, weights_path = path / _METADATA, path / _WEIGHTS
        if not meta_path.is_file() or not weights_path.is_file():
            raise FileNotFoundError(f"no reduced-model artifact at {path} (expected {_METADATA} and {_WEIGHTS})")
        meta = read_metadata(path)
        if meta.get("spec_hash") != spec.spec_hash:
            raise ValueError(
                f"reduced-model artifact {path} was calibrated for arm '{meta.get('spec_name')}' "
                f"(spec hash {meta.get('spec_hash')}), but the arm in use is '{spec.name}' (spec hash "
                f"{spec.spec_hash}); recalibrate with `softarm calibrate` for this arm"
            )
        blob = weights_path.read_bytes()
        if hashlib.sha256(blob).hexdigest() != meta.get("weights_sha256"):
            raise ValueError(
                f"reduced-model artifact {path} is corrupted: {_WEIGHTS} does not match the SHA-256 recorded in "
                f"{_METADATA}; recalibrate"
            )
        try:
            import io

            state = torch.load(io.BytesIO(blob), map_location=map_location, weights_only=True)
            config_dict = dict(meta["config"])
            config_dict["hidden"] = tuple(config_dict["hidden"])
            config = ReducedConfig(**config_dict)
            model = cls(spec, config)
            model.load_state_dict(state)
        except (KeyError, TypeError, RuntimeError, EOFError, ValueError) as exc:  # torch raises several kinds
            raise ValueError(f"reduced-model artifact {path} is corrupted or incompatible: {exc}") from exc
        model.metadata = meta
        return model.to(map_location)


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata.json of an artifact directory, with a clear error if it is unreadable."""
    meta_path = Path(path) / _METADATA
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"reduced-model artifact {path} is corrupted: {_METADATA} is not valid JSON ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("level") != ReducedModel.name:
        raise ValueError(f"{meta_path} is not a reduced-model artifact's metadata")
    if meta.get("format") != ARTIFACT_FORMAT:
        raise ValueError(f"reduced-model artifact {path} has format {meta.get('format')}; expected {ARTIFACT_FORMAT}")
    return meta


def pcc_points(lengths: torch.Tensor, spec: ArmSpec, points_per_arc: int, points_per_passive: int) -> torch.Tensor:
    """The PCC backbone points of `softarm_fem.kinematics.backbone`, evaluated with all points of a piece at once.

    Same chain, same points (a test checks equality); `kinematics.backbone` walks point by point, which is the
    reduced model's bottleneck at batch 4,096. Returns (B, N, 3) [m] for chamber lengths (B, 6) [m].
    """
    dtype, device = lengths.dtype, lengths.device
    rot = torch.as_tensor(spec.mounting.rotation, dtype=dtype, device=device).expand(len(lengths), 3, 3)
    pos = torch.as_tensor(spec.mounting.base_position, dtype=dtype, device=device).expand(len(lengths), 3)
    points = [pos[:, None]]
    for j, seg in enumerate(spec.segments):
        pieces = [("straight", seg.base_length), ("arc", seg.active_length), ("straight", seg.cap_length)]
        if j == 0:
            pieces.append(("straight", spec.connector.length))
        for kind, rest_len in pieces:
            if rest_len == 0.0:
                continue
            if kind == "straight":
                n = points_per_passive
                t = torch.arange(1, n + 1, dtype=dtype, device=device) / n * rest_len  # (n,)
                points.append(pos[:, None] + t[None, :, None] * rot[:, None, :, 2])
                pos = pos + rest_len * rot[:, :, 2]
                continue
            n = points_per_arc
            s, a, c = bend_state(lengths[:, 3 * j : 3 * j + 3], spec, j)
            t = torch.arange(1, n + 1, dtype=dtype, device=device) / n  # (n,)
            d_pos, d_rot = arc_pose(s[:, None] * t, a[:, None] * t, c[:, None] * t)  # (B, n, 3), (B, n, 3, 3)
            points.append(pos[:, None] + torch.einsum("bij,bnj->bni", rot, d_pos))
            pos = points[-1][:, -1]
            rot = rot @ d_rot[:, -1]
    return torch.cat(points, 1)


def _skew(g: torch.Tensor) -> torch.Tensor:
    """S (3, 3) with r @ S = r x g for row vectors r."""
    z = torch.zeros((), dtype=g.dtype, device=g.device)
    # (r x g)_i = sum_k r_k S_ki; r x g = (r1 g2 - r2 g1, r2 g0 - r0 g2, r0 g1 - r1 g0)
    return torch.stack(
        [
            torch.stack([z, -g[2], g[1]]),
            torch.stack([g[2], z, -g[0]]),
            torch.stack([-g[1], g[0], z]),
        ]
    )


def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Cross product along dim 1 of (B, 3, E) tensors."""
    a0, a1, a2 = a.unbind(1)
    b0, b1, b2 = b.unbind(1)
    return torch.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], 1)


def _rotate(rotvec: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v (B, 3, E) by rotation vectors (B, 3, E) (Rodrigues), smooth at zero rotation."""
    ang2 = (rotvec * rotvec).sum(1, keepdim=True)
    small = ang2 < 1e-8
    ang = torch.sqrt(torch.where(small, torch.ones_like(ang2), ang2))
    # sin(a)/a and (1 - cos a)/a^2 with their series near 0
    s = torch.where(small, 1.0 - ang2 / 6.0, torch.sin(ang) / ang)
    c = torch.where(small, 0.5 - ang2 / 24.0, (1.0 - torch.cos(ang)) / (ang * ang))
    kxv = _cross(rotvec, v)
    return v + s * kxv + c * _cross(rotvec, kxv)


# ----------------------------------------------------------------------------------------------------------------
# fitting
def _converged_arrays(data: SweepResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ok = data.converged
    return data.pressures[ok], data.payload[ok], data.tip[ok]


def mean_error(pred: np.ndarray, tip: np.ndarray) -> float:
    """Mean Euclidean tip error [m] between (B, 3) arrays."""
    return float(np.linalg.norm(pred - tip, axis=1).mean()) if len(tip) else math.nan


def fit_reduced(
    spec: ArmSpec,
    data: SweepResult,
    config: ReducedConfig | None = None,
    *,
    progress: bool = False,
    threads: int | None = 1,
) -> tuple[ReducedModel, FitReport]:
    """Calibrate a reduced model on FE samples: physics parameters by least squares, then the residual MLP.

    Args:
        spec: the arm (must be the dataset's; checked through the manifest's spec hash).
        data: an FE dataset; non-converged samples are excluded (and counted in the report).
        config: model structure and fit settings.
        progress: print the MLP's validation error now and then.
        threads: torch intra-op threads during the fit (None: leave torch's setting alone).

    Returns:
        the fitted model (CPU, float64 buffers, float32 MLP) and the report of what each stage bought.
    """
    with _torch_threads(threads):
        return _fit(spec, data, config or ReducedConfig(), progress)


@contextlib.contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    # small tensors: one intra-op thread is as fast on an idle machine and far faster on a busy one
    if n is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _fit(spec: ArmSpec, data: SweepResult, cfg: ReducedConfig, progress: bool) -> tuple[ReducedModel, FitReport]:
    from scipy.optimize import least_squares

    if data.manifest.get("spec_hash") not in (None, spec.spec_hash):
        raise ValueError(
            f"dataset was produced for spec hash {data.manifest.get('spec_hash')}, the arm in use has {spec.spec_hash}"
        )
    p, m, tip = _converged_arrays(data)
    n_failed = data.n_failed
    if len(p) < 20:
        raise ValueError(f"only {len(p)} converged FE samples; at least 20 are needed to calibrate")
    rng = np.random.default_rng(cfg.seed)
    perm = rng.permutation(len(p))
    n_val = max(1, int(round(cfg.validation_fraction * len(p))))
    val, train = perm[:n_val], perm[n_val:]
    model = ReducedModel(spec, cfg)
    pt, mt = torch.as_tensor(p), torch.as_tensor(m)

    def physics_tip(params: np.ndarray | None, idx: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            th = None if params is None else torch.as_tensor(params)
            return model.physics_tip_torch(pt[idx], mt[idx], th).numpy()

    from softarm_fem.kinematics import tip_position as pcc_tip

    pcc_mae = mean_error(pcc_tip(p[val], spec), tip[val])
    nominal_mae = mean_error(physics_tip(np.zeros(len(PHYSICS_PARAMETERS)), val), tip[val])

    t0 = time.perf_counter()
    sub = train[: cfg.physics_fit_samples]

    def residuals(th: np.ndarray) -> np.ndarray:
        return ((physics_tip(th, sub) - tip[sub]) * 1e3).ravel()  # [mm]: well-scaled for the solver

    sol = least_squares(residuals, np.zeros(len(PHYSICS_PARAMETERS)), method="trf", x_scale=1.0, diff_step=1e-4)
    model.physics.copy_(torch.as_tensor(sol.x))
    physics_seconds = time.perf_counter() - t0
    physics_mae = mean_error(physics_tip(None, val), tip[val])

    residual_mae = physics_mae
    t1 = time.perf_counter()
    if cfg.residual:
        residual_mae = _train_residual(model, pt, mt, torch.as_tensor(tip), train, val, cfg, progress)
    residual_seconds = time.perf_counter() - t1
    report = FitReport(
        n_train=len(p),
        n_excluded_failed=n_failed,
        pcc_mae=pcc_mae,
        nominal_physics_mae=nominal_mae,
        physics_mae=physics_mae,
        residual_mae=residual_mae,
        physics_seconds=physics_seconds,
        residual_seconds=residual_seconds,
        physics_parameters=dict(zip(PHYSICS_PARAMETERS, (float(v) for v in sol.x), strict=True)),
    )
    return model, report


def _train_residual(
    model: ReducedModel,
    p: torch.Tensor,
    m: torch.Tensor,
    tip: torch.Tensor,
    train: np.ndarray,
    val: np.ndarray,
    cfg: ReducedConfig,
    progress: bool,
) -> float:
    """Fit the MLP to the physics stage's remaining error; keeps the weights with the best validation MAE."""
    torch.manual_seed(cfg.seed)
    with torch.no_grad():
        target = tip - model.physics_tip_torch(p, m)  # (N, 3) [m]
        x = model._features(p, m).float()
    scale = target[train].std(0).clamp_min(1e-6)
    model.residual_scale.copy_(scale)
    y = (target / scale).float()
    mlp = model.mlp.float()
    for mod in mlp.modules():  # a fresh, seeded initialisation whatever the module held before
        if isinstance(mod, nn.Linear):
            mod.reset_parameters()
    opt = torch.optim.AdamW(mlp.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=cfg.learning_rate, total_steps=cfg.steps, pct_start=0.05, final_div_factor=50.0
    )
    gen = torch.Generator().manual_seed(cfg.seed)
    tr = torch.as_tensor(train)
    va = torch.as_tensor(val)
    scale_f = scale.float()
    best = (math.inf, None)
    check_every = max(1, cfg.steps // 40)
    for step in range(cfg.steps):
        idx = tr[torch.randint(len(tr), (min(cfg.batch_size, len(tr)),), generator=gen)]
        pred = mlp(x[idx])
        # the Euclidean error is what is reported; a smooth L1 on its components trains it well
        loss = nn.functional.smooth_l1_loss(pred, y[idx], beta=0.05)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if step % check_every == check_every - 1 or step == cfg.steps - 1:
            with torch.no_grad():
                err = ((mlp(x[va]) - y[va]) * scale_f).norm(dim=1).mean().item()
            if err < best[0]:
                best = (err, {k: v.clone() for k, v in mlp.state_dict().items()})
            if progress:
                print(f"  residual MLP step {step + 1}/{cfg.steps}: validation MAE {err * 1e3:.3f} mm")
    assert best[1] is not None
    mlp.load_state_dict(best[1])
    return float(best[0])


def evaluate_levels(
    levels: dict[str, Any], pressures: np.ndarray, payload: np.ndarray, tip: np.ndarray
) -> dict[str, np.ndarray]:
    """Per-sample Euclidean tip error [m] (B,) of each level against reference tips (B, 3) [m]."""
    return {name: np.linalg.norm(lv.tip_position(pressures, payload) - tip, axis=1) for name, lv in levels.items()}
