"""The dynamic reduced model: a batch of arms in time at the control period, in torch (CPU or CUDA).

See `fidelity_levels.reduced_time` for the equations. State is held in tensors; dtype and device follow the
pressures given to `reset`, as the static reduced model follows its inputs. `reset(..., variation=RowVariation(...))`
gives each row its own actuation time constant, creep scale and sensor noise (domain randomisation).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch

from softarm_fem.chamber import chamber_lengths
from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_dynamics import DEFAULT_TIME_STEP
from softarm_fem.kinematics import backbone_from_lengths
from softarm_fem.spec import ArmSpec

from ..reduced import ReducedModel
from ..time_fe import Effects
from .artifact import load_artifact, save_artifact
from .config import ReducedTimeConfig, RowVariation
from .inputs import TorchActuation, TorchCreep
from .modes import ModalLaw, bending_matrix, propagator
from .sensor import TorchTipSensor

_BENDING = [1, 2, 4, 5]  # module coordinates that the modes move (bending x, y of modules 1 and 2)


class ReducedTimeModel:
    """A batch of arms in time: static reduced map + low-order modes + actuation, creep and sensor.

    The reduced level in time (`fidelity_levels.protocol.TimePlant` on torch tensors, `name = "reduced_time"`).

    Usage: `reset(pressures, payload)`, then `step(commands)` once per control period. `reset(..., variation=...)`
    randomises the arm per row (`RowVariation`) until the next reset.

    Args:
        static: the calibrated static reduced model (its artifact fixes the arm).
        law: the modal law (frequencies and damping), from `fit_reduced_time` or an artifact.
        config: structure and effects.

    Attributes:
        spec: the arm.
        control_period: seconds per step [s].
        substeps: sub-intervals per step [-].
    """

    name = "reduced_time"  # the level's name (training runs and policies record it)

    def __init__(self, static: ReducedModel, law: ModalLaw, config: ReducedTimeConfig | None = None) -> None:
        self.static = static
        self.law = law
        self.config = config or ReducedTimeConfig()
        self.spec = static.spec
        cfg, spec = self.config, self.spec
        self.effects = cfg.effects
        self.control_period = float(spec.control.period if cfg.control_period is None else cfg.control_period)
        default_substeps = max(1, math.ceil(self.control_period / DEFAULT_TIME_STEP - 1e-9))
        self.substeps = default_substeps if cfg.substeps is None else cfg.substeps
        e = self.effects
        self._act = TorchActuation(spec.actuation, ideal=not e.lag)
        self._creep = TorchCreep(spec.material, enabled=e.creep)
        self._sensor = TorchTipSensor(spec.sensing, enabled=e.sensing)
        self._time = 0.0
        self._started = False
        self._variation: RowVariation | None = None
        self.metadata: dict[str, Any] = {}

    # ------------------------------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time since the last reset [s]."""
        return self._time

    @property
    def variation(self) -> RowVariation | None:
        """The per-row variation given to the last reset (None: the arm's own values for every row)."""
        return self._variation

    @property
    def tip(self) -> torch.Tensor:
        """True tips at the current time [m]. Shape: (B, 3)."""
        return self._tip

    @property
    def pose(self) -> torch.Tensor:
        """The dynamic pose of the pressure form in module coordinates (mean, bending x, y per module) [Pa]; the tip
        is the static map at `pose @ inverse(bending_matrix).T`. Shape: (B, 6)."""
        return self._q

    @property
    def effective(self) -> torch.Tensor:
        """Effective (creep-filtered) pressures at the current time [Pa]. Shape: (B, 6)."""
        return self._pe

    @property
    def chamber_pressures(self) -> torch.Tensor:
        """Chamber pressures at the current time [Pa]. Shape: (B, 6)."""
        return self._act.pressures

    def with_effects(self, effects: Effects) -> ReducedTimeModel:
        """The same calibrated model with other effects (a new, un-reset model)."""
        return ReducedTimeModel(self.static, self.law, replace(self.config, effects=effects))

    def to(self, device: str | torch.device) -> ReducedTimeModel:
        """Move the static map and the law to `device` (reset afterwards)."""
        self.static = self.static.to(device)
        self.law = self.law.to(device)
        return self

    # ------------------------------------------------------------------------------------------------------------
    def reset(
        self,
        pressures: torch.Tensor,
        payload: torch.Tensor,
        generator: torch.Generator | None = None,
        variation: RowVariation | None = None,
    ) -> torch.Tensor:
        """Every arm at rest in static equilibrium under `pressures` (B, 6) [Pa] with `payload` (B,) [kg].

        Args:
            pressures: start pressures within the bounds; their dtype and device are the model's from now on.
            payload: tip payloads [kg].
            generator: the sensor noise's generator, on the pressures' device (None: a new one seeded with the
                arm's `sensing.seed`).
            variation: per-row time constants, creep scales and sensor noise until the next reset (None, or a
                field None: the arm's own values). The noise draws do not depend on it: the same generator state
                gives the same standard-normal draws, scaled by each row's standard deviation.

        Returns:
            The measured tips at t = 0 [m], shape (B, 3).

        Raises:
            SoftarmInputError: a variation field of another shape than (B,) or with a value outside its range.
        """
        p = self._check(pressures, "start pressures", any_rows=True)
        m = torch.as_tensor(payload, dtype=p.dtype, device=p.device).reshape(-1)
        if m.shape != (p.shape[0],) or not bool(torch.isfinite(m).all()) or bool((m < 0).any()):
            raise ValueError(f"payload must be {p.shape[0]} finite values >= 0 kg, got shape {tuple(m.shape)}")
        tau, scale, noise = self._check_variation(variation, p)
        self._variation = variation
        self._m = m
        self._time = 0.0
        self._act.reset(p, time_constant=tau)
        self._creep.reset(p, scale=scale)
        self._pe = p
        self._bmat = bending_matrix(self.spec, p.dtype).to(p.device)
        self._binv = torch.linalg.inv(self._bmat)
        self._tip = self.static.tip_position_torch(p, m)
        self._q = p @ self._bmat.T  # the dynamic pose (pressure form) in module coordinates
        self._xs = self._tip  # static equilibrium at the effective pressures (tip form)
        self._v: Any = None  # rates of the moving coordinates (None: at rest)
        self._sensor.reset(0.0, self._tip, generator, noise=noise)
        self._started = True
        return self._sensor.read(0.0)

    def step(self, commands: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Hold `commands` (B, 6) [Pa] (within the pressure bounds) for one control period.

        Returns:
            (measured tips, true tips) at the end of the period [m], each (B, 3).
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        u = self._check(commands, "commands")
        t0, n, period = self._time, self.substeps, self.control_period
        times = [t0 + period * (k + 1) / n for k in range(n)]
        times[-1] = t0 + period
        self._act.command(t0, u)
        pe = self._creep.advance(times, self._act.advance(times))  # (n, B, 6)
        # the sensor needs the tips only from one sub-interval before the oldest sample a later read can see
        horizon = times[-1] - self._sensor.history - period / n
        k0 = next((k for k in range(n - 1) if times[k] >= horizon), n - 1)
        if self.effects.inertia:
            tips = self._pressure_form(pe, k0) if self.config.form == "pressure" else self._tip_form(pe, k0)
        else:
            tip = self.static.tip_position_torch(pe[-1], self._m)
            tips = _along_path(self._pe, pe[k0:], self._tip, tip)
        self._pe = pe[-1]
        self._tip = tips[-1]
        self._time = times[-1]
        self._sensor.record(times[k0:], tips)
        return self._sensor.read(self._time), self._tip

    # ------------------------------------------------------------------------------------------------------------
    def _pressure_form(self, pe: torch.Tensor, k0: int) -> torch.Tensor:
        """Modes on the modules' bending coordinates; tip = static map at the dynamic pose (one call). Returns the
        tips at substeps k0..n-1 (n - k0, B, 3).

        Struct of arrays: each coordinate is a contiguous (B, 2) tensor over the two modules, and the per-row
        coefficients are expanded to that shape, because broadcasting over the innermost dimension is ~20x slower
        on the CPU than same-shaped elementwise work.
        """
        target = pe @ self._bmat.T  # (n, B, 6) module coordinates of the effective pressures
        end = target[-1]
        omega, zeta = self.law(end, self._m)  # (B, direction, mode)
        d = self._base_axis(pe[-1], end)  # modal axes, the same for both modules: in-plane and across it
        cx, cy = (d[:, i : i + 1].expand(-1, 2).contiguous() for i in range(2))  # (B, 2) each
        shape, shape_inv = self.law.shapes(end.dtype)
        vt, vti = shape.T.contiguous(), shape_inv.T.contiguous()

        def local(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            # (.., B, module) world axes -> modal coordinates (.., B, mode) along and across d
            return (cx * x + cy * y) @ vti, (cx * y - cy * x) @ vti

        along_t, across_t = local(target[..., [1, 4]], target[..., [2, 5]])  # (n, B, 2) each
        q0 = self._q
        ya, yc = local(q0[:, [1, 4]], q0[:, [2, 5]])
        va, vc = (torch.zeros_like(ya), torch.zeros_like(yc)) if self._v is None else local(*self._v)
        f = propagator(omega, zeta, self.control_period / self.substeps)  # each (B, direction, mode)
        fa = [c[:, 0].contiguous() for c in f]
        fc = [c[:, 1].contiguous() for c in f]
        kept = []
        for k in range(target.shape[0]):
            za, zc = ya - along_t[k], yc - across_t[k]
            ya, va = (
                torch.addcmul(torch.addcmul(along_t[k], fa[0], za), fa[1], va),
                torch.addcmul(fa[2] * za, fa[3], va),
            )
            yc, vc = (
                torch.addcmul(torch.addcmul(across_t[k], fc[0], zc), fc[1], vc),
                torch.addcmul(fc[2] * zc, fc[3], vc),
            )
            if k >= k0:
                kept.append((ya @ vt, yc @ vt))
        ya, yc, va, vc = ya @ vt, yc @ vt, va @ vt, vc @ vt  # modal -> module coordinates
        self._v = (cx * va - cy * vc, cy * va + cx * vc)
        bx, by = cx * ya - cy * yc, cy * ya + cx * yc
        q_end = torch.stack([end[:, 0], bx[:, 0], by[:, 0], end[:, 3], bx[:, 1], by[:, 1]], 1)
        tip = self.static.tip_position_torch(q_end @ self._binv.T, self._m)
        # the tips inside the period (for the sensor only) on the straight line between the period's end tips, at
        # the pose's progress along it (in the modal axes: a rotation keeps the dot products)
        y0a, y0c = (v @ vt for v in local(q0[:, [1, 4]], q0[:, [2, 5]]))
        a0 = torch.stack([q0[:, 0], q0[:, 3], y0a[:, 0], y0a[:, 1], y0c[:, 0], y0c[:, 1]], -1)
        tail = target[k0:]
        path = torch.stack(
            [
                torch.stack([t[:, 0], t[:, 3], a[:, 0], a[:, 1], c[:, 0], c[:, 1]], -1)
                for t, (a, c) in zip(tail, kept, strict=True)
            ]
        )
        tips = _along_path(a0, path, self._tip, tip)
        self._q = q_end
        return tips

    def swing_axis(self, pressures: torch.Tensor) -> torch.Tensor:
        """The in-plane swing's horizontal axis in the world frame (B, 3) [-] at effective pressures (B, 6) [Pa], as
        `config.swing_axes` sets it (`config.SWING_AXES`); the out-of-plane swing is across it.

        `radial`: the unit vector from the base to the tip, projected on the horizontal plane ((1, 0, 0) for a tip
        on the vertical through the base). The FE's eigenvectors of the first bending pair move the tip radially
        (the higher mode) and tangentially (the lower), within a few degrees where the pair is split. The tip here is
        the PCC tip without sag: gravity moves the tip mostly vertically, so it keeps the azimuth to a few degrees, at
        a tenth of the cost of a static-map call. `bending`: the sum of the modules' bending vectors b_1 + b_2 turned
        into the world frame.
        """
        q = pressures @ bending_matrix(self.spec, pressures.dtype).to(pressures.device).T
        axis = torch.cat([self._base_axis(pressures, q), torch.zeros_like(pressures[:, :1])], 1)
        return axis @ pressures.new_tensor(self.spec.mounting.rotation).T  # base frame -> world

    def _base_axis(self, pressures: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """The in-plane swing axis (B, 2) in the base frame, where the bending coordinates live, at pressures (B, 6)
        [Pa] (module coordinates q)."""
        if self.config.swing_axes == "bending":
            return _unit(q[:, [1, 2]] + q[:, [4, 5]], 1e-9 * self.law.pressure_scale)
        tip = backbone_from_lengths(chamber_lengths(pressures, self.spec), self.spec, 1, 1).positions[:, -1]
        radial = (tip - tip.new_tensor(self.spec.mounting.base_position)) * tip.new_tensor([1.0, 1.0, 0.0])
        axis = radial @ pressures.new_tensor(self.spec.mounting.rotation)  # world -> base frame
        return _unit(axis[:, :2], 1e-9)

    def _tip_form(self, pe: torch.Tensor, k0: int) -> torch.Tensor:
        """Modes on the tip about the static map at the effective pressures (one static call per step). Returns the
        tips at substeps k0..n-1."""
        xs_end = self.static.tip_position_torch(pe[-1], self._m)
        xs = _along_path(self._pe, pe, self._xs, xs_end)  # (n, B, 3) equilibrium along the period
        omega, zeta = (v[:, :, 0] for v in self.law(pe[-1] @ self._bmat.T, self._m))  # the first mode only
        # radial, tangential (horizontal) and vertical axes; radial and vertical swing with the in-plane mode
        d = _unit(xs_end[:, :2] - xs_end.new_tensor(self.spec.mounting.base_position[:2]), 1e-9)
        rot = _Frame2(d)
        w3 = torch.stack([omega[:, 0], omega[:, 1], omega[:, 0]], 1)
        z3 = torch.stack([zeta[:, 0], zeta[:, 1], zeta[:, 0]], 1)
        f11, f12, f21, f22 = propagator(w3, z3, self.control_period / self.substeps)
        v = torch.zeros_like(self._tip) if self._v is None else self._v
        yl, vl = rot.to_local3(self._tip), rot.to_local3(v)
        out = []
        for k in range(self.substeps):
            a = rot.to_local3(xs[k])
            z = yl - a
            yl, vl = f11 * z + f12 * vl + a, f21 * z + f22 * vl
            if k >= k0:
                out.append(rot.to_world3(yl))
        self._v = rot.to_world3(vl)
        self._xs = xs_end
        return torch.stack(out)

    def _bounds(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        lower, upper = self.spec.pressure_bounds
        return like.new_tensor(lower), like.new_tensor(upper)

    def _check_variation(
        self, variation: RowVariation | None, p: torch.Tensor
    ) -> tuple[torch.Tensor | None, torch.Tensor | None, torch.Tensor | None]:
        """The variation's fields as (B, 1) tensors in the pressures' dtype and device (None: the arm's value).

        Raises:
            SoftarmInputError: not a RowVariation, a field not of shape (B,), or a value outside its range.
        """
        if variation is None:
            return None, None, None
        if not isinstance(variation, RowVariation):
            raise SoftarmInputError(f"variation = {variation!r} must be a RowVariation or None")
        rows = p.shape[0]
        g_sum = float(sum(self.spec.material.prony_moduli))

        def check(name: str, unit: str, valid: str, bad: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor | None:
            value = getattr(variation, name)
            if value is None:
                return None
            v = torch.as_tensor(value)
            if v.shape != (rows,):
                bracketed = unit if unit.startswith("[") else f"[{unit}]"
                raise SoftarmInputError(
                    f"RowVariation.{name} must have shape ({rows},) {bracketed} (one value per row), got "
                    f"{tuple(v.shape)}"
                )
            v = v.to(dtype=p.dtype, device=p.device)
            wrong = ~torch.isfinite(v) | bad(v)
            if bool(wrong.any()):
                row = int(torch.nonzero(wrong)[0, 0])
                raise SoftarmInputError(
                    f"RowVariation.{name} = {float(v[row]):g} {unit} (row {row}) must be a finite number {valid}"
                )
            return v[:, None]

        creep_valid = ">= 0" if g_sum == 0.0 else f"in [0, {1.0 / g_sum:g}) (scale * sum(prony_moduli) < 1)"
        return (
            check("time_constant", "s", "> 0 s", lambda v: v <= 0.0),
            check("creep_scale", "[-]", creep_valid, lambda v: (v < 0.0) | (v * g_sum >= 1.0)),
            check("noise", "m", ">= 0 m", lambda v: v < 0.0),
        )

    def _check(self, pressures: torch.Tensor, what: str, any_rows: bool = False) -> torch.Tensor:
        """`pressures` as a float tensor, refused unless (B, 6) within the bounds (B the batch since the last reset,
        or any with `any_rows`: a reset may change the batch)."""
        p = torch.as_tensor(pressures)
        if not p.is_floating_point():
            p = p.to(torch.float64)
        fixed = self._started and not any_rows
        if p.dim() != 2 or p.shape[1] != 6 or (fixed and p.shape[0] != self._m.shape[0]):
            rows = self._m.shape[0] if fixed else "B"
            raise ValueError(f"{what} must have shape ({rows}, 6) [Pa], got {tuple(p.shape)}")
        lower, upper = self._bounds(p)
        tol = 1e-9 * torch.clamp(upper, min=1.0)
        bad = ~torch.isfinite(p) | (p < lower - tol) | (p > upper + tol)
        if bool(bad.any()):
            row, col = (int(i) for i in torch.nonzero(bad)[0])
            raise ValueError(
                f"{what}: chamber pressure {float(p[row, col]) / 1e3:g} kPa is outside [{float(lower[col]) / 1e3:g}, "
                f"{float(upper[col]) / 1e3:g}] kPa (row {row}, segment {col // 3 + 1}, chamber {col % 3 + 1})"
            )
        return p

    # ------------------------------------------------------------------------------------------------------------
    def save(self, path: str | Path, static_path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
        """Write the artifact directory `path` (see `fidelity_levels.reduced_time.artifact`)."""
        return save_artifact(self, path, static_path, metadata)

    @classmethod
    def load(
        cls,
        path: str | Path,
        spec: ArmSpec,
        config: ReducedTimeConfig | None = None,
        map_location: str = "cpu",
        static_path: str | Path | None = None,
    ) -> ReducedTimeModel:
        """Load an artifact written by `save` for the arm `spec` (`fidelity_levels.reduced_time.artifact`); `config`
        gives the effects; `static_path` the static artifact if it moved.

        Raises:
            SoftarmInputError: another arm, an edited artifact, or another static model.
        """
        parts = load_artifact(path, spec, config, map_location, static_path)
        model = cls(parts.static, parts.law, parts.config)
        model.metadata = parts.metadata
        return model


def _along_path(a0: torch.Tensor, a: torch.Tensor, x0: torch.Tensor, x1: torch.Tensor) -> torch.Tensor:
    """x (m, B, 3) along the period: x0 + s_k (x1 - x0), s_k the projection of a_k - a0 on a_end - a0 (a (m, B, D):
    pressures or poses at the last m substeps, a[-1] the period's end); exact at the end, and wherever the path of a
    is straight and x linear in it. Where a does not move, s = 1."""
    da = a[-1] - a0
    den = (da * da).sum(-1)
    moving = den > 0
    s = ((a - a0) * da).sum(-1) / torch.where(moving, den, torch.ones_like(den))
    s = torch.where(moving, s, torch.ones_like(s))
    out = torch.addcmul(x0, s[..., None], x1 - x0)
    return torch.cat([out[:-1], x1[None]])


def _unit(b: torch.Tensor, tiny: float) -> torch.Tensor:
    """Rows of b (B, 2) normalised; (1, 0) where |b| <= tiny (a straight arm: the two swings share a frequency)."""
    norm = torch.sqrt((b * b).sum(1, keepdim=True))
    small = norm <= tiny
    return torch.where(
        small, torch.tensor([1.0, 0.0], dtype=b.dtype, device=b.device), b / torch.where(small, 1.0, norm)
    )


class _Frame2:
    """A horizontal 2-D rotation per row: local = (along d, across d); `3` variants keep the third axis as is."""

    def __init__(self, d: torch.Tensor) -> None:
        self.ax, self.ay = d[:, 0:1], d[:, 1:2]  # (B, 1) each: the unit vector d (B, 2)
        self._cx, self._cy = self.ax[:, :, None], self.ay[:, :, None]  # (B, 1, 1), for (..., B, M, 2) vectors

    def to_local(self, v: torch.Tensor) -> torch.Tensor:
        """(..., B, M, 2) world -> local (along d, across d)."""
        ax, ay = self._cx, self._cy
        x, y = v[..., 0:1], v[..., 1:2]
        return torch.cat([ax * x + ay * y, ax * y - ay * x], -1)

    def to_world(self, v: torch.Tensor) -> torch.Tensor:
        """(..., B, M, 2) local -> world."""
        ax, ay = self._cx, self._cy
        x, y = v[..., 0:1], v[..., 1:2]
        return torch.cat([ax * x - ay * y, ay * x + ax * y], -1)

    def to_local3(self, v: torch.Tensor) -> torch.Tensor:
        """(B, 3) world -> (radial, tangential, vertical)."""
        x, y = v[:, 0:1], v[:, 1:2]
        return torch.cat([self.ax * x + self.ay * y, -self.ay * x + self.ax * y, v[:, 2:3]], 1)

    def to_world3(self, v: torch.Tensor) -> torch.Tensor:
        x, y = v[:, 0:1], v[:, 1:2]
        return torch.cat([self.ax * x - self.ay * y, self.ay * x + self.ax * y, v[:, 2:3]], 1)


__all__ = ["ReducedTimeModel"]
