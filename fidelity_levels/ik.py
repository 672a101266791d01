"""Bounded inverse kinematics for any differentiable (torch) tip model: projected Levenberg-Marquardt.

Unknowns are the six pressures scaled to the unit box, x = (p - lower) / (upper - lower). Each iteration solves

    (J_f^T J_f + (w + mu) I) dx = -(J_f^T r + w x)

on the free variables (those not pinned at a bound by a gradient that pushes outward), projects x + dx onto the box
and keeps the step only if the cost 1/2 |r|^2 + 1/2 w |x|^2 fell (else mu grows, per target). The redundancy
(six pressures, three tip coordinates) is resolved towards low pressures: w starts at `regularisation` and decays
geometrically to zero, so early steps prefer the lowest-pressure way to the target and the final steps solve the
pure least-squares problem, whose tip residual is then exact (the regularisation leaves no bias).

Projected LM from one start stalls at bound-constrained local minima for a few percent of strongly curled poses, so
each target starts from the pressures of the nearest tip in a table of scrambled-Sobol pressure sets (built once per
solver, at zero payload), and the few that stall are retried from low uniform pressures and the next-nearest table
entries; among the retries that reach the target the one with the lowest pressures (|x|^2) is kept.

A target is reported as reached (`success`) only if its residual is below `tolerance`; otherwise the pressures of the
closest tip found are returned with success=False, never a silent wrong answer.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Generic, TypeVar, cast

import numpy as np
import torch

from softarm_fem.errors import SoftarmInputError

from .protocol import TorchLevel

_MAX_DAMPING = 1e2  # [m^2] LM damping at which a row counts as stalled (steps ~1e-4 of the Gauss-Newton step)

ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)  # what an `IKResult` holds: numpy arrays or torch tensors
TipFunction = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
JacobianFunction = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
"""(pressures (N, 6) [Pa], payload (N,) [kg]) -> (tip (N, 3) [m], d tip / d p (N, 3, 6) [m/Pa])."""


@dataclass(frozen=True)
class IKSettings:
    """Settings of the bounded inverse kinematics."""

    max_iterations: int = 30  # [-] LM iterations per start (converged and stalled targets stop early)
    tolerance: float = 1e-6  # [m] tip residual below which a target counts as reached (1 micron)
    regularisation: float = 1e-3  # [m^2] initial weight w of |x|^2 (pull towards low pressures), decays to 0
    regularisation_decay: float = 0.3  # [-] factor on w per iteration
    regularisation_floor: float = 1e-10  # [m^2] w below this is set to 0 (its bias, ~w/|J| ~ 1e-9 m, is negligible)
    initial_damping: float = 1e-3  # [m^2] initial LM damping mu
    starts: tuple[float, ...] = (0.05, 0.5)  # [-] uniform retry starts in the unit box (fraction of range)
    table_size: int = 4096  # [-] Sobol pressure sets in the nearest-neighbour start table (0: no table)
    table_starts: int = 8  # [-] nearest table entries used as starts per target (first one, then retries)
    table_seed: int = 0  # [-] seed of the scrambled Sobol table (fixed: the IK is deterministic)

    def __post_init__(self) -> None:
        for name, least in (("max_iterations", 1), ("table_size", 0), ("table_starts", 0), ("table_seed", 0)):
            value = getattr(self, name)
            if not (isinstance(value, int | np.integer) and not isinstance(value, bool) and value >= least):
                raise SoftarmInputError(f"IKSettings.{name} = {value!r} [-] must be an integer >= {least}")
        for name, unit, low, high, strict in (
            ("tolerance", "[m]", 0.0, math.inf, True),
            ("regularisation", "[m^2]", 0.0, math.inf, False),
            ("regularisation_decay", "[-]", 0.0, 1.0, False),
            ("regularisation_floor", "[m^2]", 0.0, math.inf, False),
            ("initial_damping", "[m^2]", 0.0, math.inf, True),
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and (value > low if strict else value >= low) and value <= high):
                valid = f"{'(' if strict else '['}{low:g}, {high:g}{']' if math.isfinite(high) else ')'}"
                raise SoftarmInputError(f"IKSettings.{name} = {value!r} {unit} must be finite and in {valid}")
        if not all(0.0 <= f <= 1.0 for f in self.starts):
            raise SoftarmInputError(
                f"IKSettings.starts = {self.starts!r} [-] must each be in [0, 1] (fraction of each pressure range)"
            )
        if not self.starts and (self.table_size == 0 or self.table_starts == 0):
            raise SoftarmInputError(
                "IKSettings.starts = () gives no start and neither does the table (table_size or table_starts is "
                "0): give at least one uniform start in [0, 1]"
            )


@dataclass(frozen=True)
class IKResult(Generic[ArrayT]):
    """Result of a batched inverse kinematics solve: all numpy arrays or all torch tensors (`ArrayT`).

    Attributes:
        pressures: (B, 6) [Pa] within the bounds.
        tip: (B, 3) [m] tip that these pressures reach on the model the IK was solved on.
        residual: (B,) [m] |tip - target|.
        success: (B,) bool, residual < tolerance.
    """

    pressures: ArrayT
    tip: ArrayT
    residual: ArrayT
    success: ArrayT

    def numpy(self) -> IKResult[np.ndarray]:
        """A copy with numpy arrays."""

        def conv(v: np.ndarray | torch.Tensor) -> np.ndarray:
            return v.detach().cpu().numpy() if isinstance(v, torch.Tensor) else np.asarray(v)

        return IKResult(*(conv(v) for v in (self.pressures, self.tip, self.residual, self.success)))


def tip_jacobian(tip_fn: TipFunction, p: torch.Tensor, payload: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Tip (N, 3) [m] and its Jacobian d tip / d p (N, 3, 6) [m/Pa] at pressures p (N, 6) [Pa].

    Three reverse passes (one per tip coordinate; the samples are independent, so each pass gives a whole row
    block). Works inside `torch.inference_mode` callers too: it leaves inference mode for the autograd passes.
    """
    with torch.inference_mode(False):
        return _jacobian(tip_fn, p.clone(), payload.clone())


JACOBIAN_STEP = 100.0
"""[Pa] step of `central_tip_jacobian`: 0.05 % of a 200 kPa chamber range. On the calibrated reduced model its
central differences agree with the autograd Jacobian to ~1e-6 of the largest entry; a smaller step loses to the
rounding of the float32 residual network (1e-5 at 10 Pa), a larger one to the O(step^2) truncation."""


def central_tip_jacobian(
    tip_fn: TipFunction, p: torch.Tensor, payload: torch.Tensor, step: float = JACOBIAN_STEP
) -> tuple[torch.Tensor, torch.Tensor]:
    """Tip (N, 3) [m] and d tip / d p (N, 3, 6) [m/Pa] by central differences with `step` [Pa]: the 13 pressure sets
    of each point (p, p +- step e_j) in one batched forward pass, no autograd graph.

    On the reduced model (a fixed-point sag solve of many small operations, where one pass over 13 rows costs about
    what one over a single row does) it is ~9x cheaper than the three reverse passes of `tip_jacobian` on one point
    (a controller's decision), ~3x on 64 and 1.4x on 256; from ~500 on `tip_jacobian` is cheaper (13x the rows).
    The pressures may leave the bounds by `step`: the reduced model is smooth across them (at 0 and 200 kPa its
    central differences agree with autograd as inside the box). The differences are taken in float64
    whatever the dtype of `p` (in float32 the tip's rounding over 2 x 100 Pa costs 3-4 digits: 5e-4 of the largest
    entry), so `tip_fn` must accept float64 pressures (the reduced model computes in their dtype); the answer comes
    back in the dtype of `p`.
    """
    n, k = p.shape
    x = p.detach().double()
    shifts = torch.eye(k, dtype=x.dtype, device=x.device) * step
    rows = torch.cat([x[:, None], x[:, None] + shifts, x[:, None] - shifts], 1).reshape(-1, k)
    with torch.no_grad():
        tips = tip_fn(rows, payload.detach().double().repeat_interleave(2 * k + 1)).reshape(n, 2 * k + 1, -1)
    jac = ((tips[:, 1 : k + 1] - tips[:, k + 1 :]) / (2.0 * step)).transpose(1, 2)
    return tips[:, 0].to(p.dtype), jac.to(p.dtype)


def level_tip_jacobian(
    level: TorchLevel, p: torch.Tensor, payload: torch.Tensor, central: bool = False
) -> tuple[torch.Tensor, torch.Tensor]:
    """Tip (N, 3) [m] and Jacobian (N, 3, 6) [m/Pa] of a torch level: its own `tip_and_jacobian_torch` where it has
    one (PCC: analytic), else `tip_jacobian` of its `tip_position_torch` (autograd), or `central_tip_jacobian` with
    `central=True`."""
    own = getattr(level, "tip_and_jacobian_torch", None)
    if own is not None:
        return own(p, payload)
    if central:
        return central_tip_jacobian(level.tip_position_torch, p, payload)
    return tip_jacobian(level.tip_position_torch, p, payload)


CENTRAL_MAX_POINTS = 256
"""[-] `LastJacobian` takes central differences up to this many points, three reverse passes above: measured on the
calibrated reduced model on one core, the batched forward pass is 9x cheaper on one point, 1.4x on 256, and the
integral prior's step at 512 training environments 6 % dearer (141 vs 133 ms)."""


class LastJacobian:
    """The tip Jacobian that the model-based controllers and priors in time linearise with, remembering its last
    answer: `level_tip_jacobian`, analytic where the level has it, else by central differences on up to
    `CENTRAL_MAX_POINTS` points (a controller's decision: one forward pass) and by autograd on more (a training
    batch). The two agree to ~1e-6 of the largest entry; the commands they lead to, to ~0.02 Pa.

    Asked again at the same pressures and payloads (values, shape, dtype and device), it returns clones of the same
    tip and Jacobian instead of another pass: bit-identical to recomputing, since the level is taken as fixed (a
    model whose weights change needs a new `LastJacobian`). The model-based controllers and priors in time ask
    twice for most points: a Gauss-Newton continuation starts where the last one stopped, and the controller then
    linearises where it stops.
    """

    def __init__(self, level: TorchLevel) -> None:
        self.level = level
        self._last: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    def __call__(self, p: torch.Tensor, payload: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(tip (N, 3) [m], d tip / d p (N, 3, 6) [m/Pa]) at `p` (N, 6) [Pa] and `payload` (N,) [kg]."""
        last = self._last
        if last is not None and _same(last[0], p) and _same(last[1], payload):
            return last[2].clone(), last[3].clone()
        tip, jac = level_tip_jacobian(self.level, p, payload, central=p.shape[0] <= CENTRAL_MAX_POINTS)
        tip, jac = tip.detach(), jac.detach()
        self._last = (p.detach().clone(), payload.detach().clone(), tip.clone(), jac.clone())
        return tip, jac


def _same(a: torch.Tensor, b: torch.Tensor) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.device == b.device and torch.equal(a, b)


def _jacobian(tip_fn: TipFunction, p: torch.Tensor, payload: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    with torch.enable_grad():
        p = p.detach().requires_grad_(True)
        tip = tip_fn(p, payload)
        rows = [torch.autograd.grad(tip[:, i].sum(), p, retain_graph=i < 2)[0] for i in range(3)]
    return tip.detach(), torch.stack(rows, 1)


class StartTable:
    """Nearest-neighbour initial guesses: tips of a fixed scrambled-Sobol set of pressures (unit-box coordinates),
    searched with a k-d tree (scipy's cKDTree: ~100x cheaper than the dense distance matrix of a batch)."""

    def __init__(self, tip_fn: TipFunction, lower: torch.Tensor, upper: torch.Tensor, settings: IKSettings) -> None:
        from scipy.spatial import cKDTree
        from scipy.stats import qmc

        x = qmc.Sobol(d=6, scramble=True, seed=settings.table_seed).random(settings.table_size)
        self.x = torch.as_tensor(x, dtype=lower.dtype, device=lower.device)
        with torch.no_grad():
            zero = torch.zeros(settings.table_size, dtype=lower.dtype, device=lower.device)
            tips = tip_fn(lower + self.x * (upper - lower), zero)
        table = tips.detach().cpu().double().numpy()
        self.tree = cKDTree(table)
        span = np.ptp(table, axis=0).max()
        self._box = (table.min(axis=0) - span, table.max(axis=0) + span)

    def nearest(self, targets: torch.Tensor, k: int) -> list[torch.Tensor]:
        """The unit-box coordinates of the k nearest table tips of each target: k tensors of shape (B, 6).

        A target far outside the table's extent is searched from its nearest point on a box one extent around the
        table (beyond it the nearest tips no longer change much, and a distance of 1e160 m would overflow)."""
        query = np.clip(targets.detach().cpu().double().numpy(), *self._box)
        _, idx = self.tree.query(query, k=k)
        idx = torch.as_tensor(np.asarray(idx).reshape(len(targets), k), device=targets.device)
        x = self.x.to(device=targets.device, dtype=targets.dtype)
        return [x[idx[:, j]] for j in range(k)]


def _refine(
    jac_fn: JacobianFunction,
    x: torch.Tensor,
    tgt: torch.Tensor,
    m: torch.Tensor,
    lo: torch.Tensor,
    span: torch.Tensor,
    settings: IKSettings,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Projected LM from unit-box starts x (N, 6) towards targets tgt (N, 3); returns (x, tip) after refinement.

    Rows that have converged (residual < tolerance / 10) or stalled (regularisation gone and damping at its ceiling:
    no step lowers the cost) are frozen and dropped from the working set, so stragglers cost only themselves.
    Each trial point is evaluated with its Jacobian in one call, so an accepted step (most of them) already has the
    Jacobian of the next iteration.
    """
    n = x.shape[0]
    dtype, device = x.dtype, x.device
    eye = torch.eye(6, dtype=dtype, device=device)
    fixed = span <= 0  # a chamber whose bounds coincide is not an unknown
    x = x.clone()
    tip, jac_p = jac_fn(lo + x * span, m)
    jac = jac_p * span  # d tip / d x
    active = torch.arange(n, device=device)
    mu = torch.full((n,), settings.initial_damping, dtype=dtype, device=device)
    w = settings.regularisation
    for _ in range(settings.max_iterations):
        xa, ta, ma, mua, tip_a, jac_a = x[active], tgt[active], m[active], mu[active], tip[active], jac[active]
        r = tip_a - ta
        grad = torch.einsum("nij,ni->nj", jac_a, r) + w * xa
        free = ~(((xa <= 0.0) & (grad > 0.0)) | ((xa >= 1.0) & (grad < 0.0)) | fixed)
        jf = jac_a * free[:, None, :]
        h = jf.transpose(1, 2) @ jf + (w + mua)[:, None, None] * eye
        h = torch.where(free[:, :, None] & free[:, None, :], h, eye)
        dx = torch.linalg.solve(h, -(grad * free)[..., None])[..., 0]
        x_new = (xa + dx).clamp(0.0, 1.0)
        tip_new, jac_new = jac_fn(lo + x_new * span, ma)
        cost = 0.5 * (r * r).sum(1) + 0.5 * w * (xa * xa).sum(1)
        cost_new = 0.5 * ((tip_new - ta) ** 2).sum(1) + 0.5 * w * (x_new * x_new).sum(1)
        better = cost_new < cost
        x[active] = torch.where(better[:, None], x_new, xa)
        tip[active] = torch.where(better[:, None], tip_new, tip_a)
        jac[active] = torch.where(better[:, None, None], jac_new * span, jac_a)
        mu[active] = torch.where(better, mua / 3.0, mua * 4.0).clamp(1e-12, _MAX_DAMPING)
        w = w * settings.regularisation_decay if w > settings.regularisation_floor else 0.0
        # a row is done once its tip is within a tenth of the tolerance, even while w > 0: what is left of the
        # regularisation then moves the tip by less than that; it is stalled once no step lowers the pure
        # least-squares cost (w = 0) even at the largest damping
        done = (tip[active] - ta).norm(dim=1) < 0.1 * settings.tolerance
        if w == 0.0:
            done |= mu[active] >= _MAX_DAMPING
        active = active[~done]
        if active.numel() == 0:
            break
    return x, tip


def solve_ik(
    tip_fn: TipFunction,
    targets: torch.Tensor,
    payload: torch.Tensor,
    lower: torch.Tensor,
    upper: torch.Tensor,
    settings: IKSettings = IKSettings(),
    initial: torch.Tensor | None = None,
    table: StartTable | None = None,
    jacobian_fn: JacobianFunction | None = None,
) -> IKResult[torch.Tensor]:
    """Bounded IK for a batch of targets.

    Stage 1 refines one start per target (the warm start `initial` if given, else the nearest table entry, else the
    low uniform start). Stage 2 retries only the targets that stage 1 did not reach, from the low uniform starts and
    the next-nearest table entries, and keeps the best candidate per target.

    Args:
        tip_fn: differentiable map (pressures (N, 6) [Pa], payload (N,) [kg]) -> tips (N, 3) [m].
        targets: (B, 3) [m].
        payload: (B,) [kg].
        lower, upper: (6,) pressure bounds [Pa].
        settings: iteration and tolerance settings.
        initial: optional (B, 6) [Pa] warm start.
        table: nearest-neighbour start table (build it once with `StartTable` and reuse it).
        jacobian_fn: tip and Jacobian in one call (e.g. an analytic one); default: three autograd passes of tip_fn.

    Returns:
        `IKResult` of tensors on the targets' device and dtype.
    """
    dtype, device = targets.dtype, targets.device
    n_targets = targets.shape[0]
    span = (upper - lower).to(dtype=dtype, device=device)
    lo = lower.to(dtype=dtype, device=device)
    m = payload.to(dtype=dtype, device=device)
    n_near = settings.table_starts if table is not None else 0
    uniform = [torch.full((n_targets, 6), f, dtype=dtype, device=device) for f in settings.starts]
    skip = 0  # table entries already used as the first start
    if initial is not None:
        first = ((initial.to(dtype=dtype, device=device) - lo) / span.clamp(min=1e-300)).clamp(0.0, 1.0)
    elif table is not None and n_near > 0:
        first, skip = table.nearest(targets, 1)[0], 1
    else:
        first = uniform.pop(0)
    jacobian_fn = jacobian_fn or partial(tip_jacobian, tip_fn)
    x, tip = _refine(jacobian_fn, first, targets, m, lo, span, settings)
    residual = (tip - targets).norm(dim=1)
    failed = torch.nonzero(residual >= settings.tolerance).flatten()
    # the retries are built for the failed targets only (the k-nearest search of the whole batch is not needed)
    near = (
        table.nearest(targets[failed], n_near)[skip:] if table is not None and n_near > 0 and failed.numel() > 0 else []
    )
    retries = [u[failed] for u in uniform] + near
    if failed.numel() > 0 and retries:
        k = len(retries)
        xs = torch.cat(retries, 0)
        tg, mm = targets[failed].repeat(k, 1), m[failed].repeat(k)
        x2, tip2 = _refine(jacobian_fn, xs, tg, mm, lo, span, settings)
        res2 = (tip2 - tg).norm(dim=1).view(k, -1)
        # reached candidates ranked by pressure level, the others after them by residual
        score = torch.where(res2 < settings.tolerance, (x2 * x2).sum(1).view(k, -1), 1e6 + res2)
        best = score.argmin(0)
        pick = best * failed.numel() + torch.arange(failed.numel(), device=device)
        improve = res2.gather(0, best[None])[0] < residual[failed]
        rows = failed[improve]
        x[rows], tip[rows] = x2[pick[improve]], tip2[pick[improve]]
        residual = (tip - targets).norm(dim=1)
    return IKResult(pressures=lo + x * span, tip=tip, residual=residual, success=residual < settings.tolerance)


_TABLES: weakref.WeakKeyDictionary[object, dict[str, StartTable]] = weakref.WeakKeyDictionary()


def level_inverse(
    level: object, targets: np.ndarray, payload: np.ndarray, settings: IKSettings | None = None
) -> IKResult[np.ndarray]:
    """Bounded IK on any torch fidelity level (numpy in, numpy out), payload-aware where the level is.

    A level with its own `inverse` (PCC) is asked directly; any other `TorchLevel` is inverted by `solve_ik` on its
    `tip_position_torch` in float64, with a start table cached per level object.

    Args:
        level: a `TorchLevel` (or a level with `inverse(targets, payload) -> IKResult`).
        targets: (B, 3) [m].
        payload: (B,) [kg].
        settings: IK settings (default `IKSettings()`).
    """
    if hasattr(level, "inverse"):
        return level.inverse(targets, payload)
    if not hasattr(level, "tip_position_torch"):
        raise TypeError(f"level {getattr(level, 'name', level)!r} has neither inverse() nor tip_position_torch()")
    torch_level = cast(TorchLevel, level)  # it has tip_position_torch (checked above), so it is a torch level
    settings = settings or IKSettings()
    lower, upper = (torch.as_tensor(b, dtype=torch.float64) for b in torch_level.spec.pressure_bounds)

    def tip_fn(p: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        return torch_level.tip_position_torch(p.float() if _is_float32(level) else p, m).double()

    tables = _TABLES.setdefault(level, {})
    key = repr(settings)
    if key not in tables and settings.table_size > 0:
        tables[key] = StartTable(tip_fn, lower, upper, settings)
    t = torch.as_tensor(np.asarray(targets, dtype=float))
    m = torch.as_tensor(np.asarray(payload, dtype=float))
    return solve_ik(tip_fn, t, m, lower, upper, settings, table=tables.get(key)).numpy()


def _is_float32(level: object) -> bool:
    params = getattr(level, "parameters", None)
    if params is None:
        return False
    first = next(iter(params()), None)
    return first is not None and first.dtype == torch.float32
