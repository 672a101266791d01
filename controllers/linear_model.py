"""A linear model of the arm in time about an operating point, identified from the dynamic reduced model.

The dynamic reduced model (`fidelity_levels.reduced_time`, pressure form) is a Wiener-like system: per chamber, the
valve's dead time, rate limit and first-order lag and the silicone's creep are linear filters in pressure space; the
modes move the modules' bending coordinates (linear at a frozen modal frame, frequency and damping); the tip is the
static reduced map at the dynamic pose. `identify_linear_arm` identifies the linear part u -> q, q the dynamic pose in
chamber coordinates (`pose @ inverse(bending_matrix).T`), by the Eigensystem Realization Algorithm (Juang & Pappa
1985) from step responses of the model itself, and linearises the static map at the operating point.

About a pose at rest the model's only nonlinearities are of second order in the excursion: the modal frame follows
the direction of the bending (its rotation couples to the swing through the split between the in-plane and the
out-of-plane frequencies), the law's frequency and damping follow the pose (they multiply the swing, itself small),
and the rate limit stays inactive below `max_rate * time_constant` (50 kPa on the default arm). The identification
steps in both directions where the bounds allow, so their half difference cancels the second-order terms, and uses a
small step (10 Pa by default): the model is deterministic and its pose is read without the sensor, so nothing but
round-off (~1e-11 Pa) limits how small the step can be, and the linear model is then the model's derivative at the
operating point (what the local stability of a controller depends on). A step of a few kPa would identify a
describing function instead, and lose the slow creep under the nonlinear residual: on an arm with a 15 % split of the
first-mode pair at 40 kPa of bending, a 5 kPa step leaves a residual of ~1e-3 of the response in the Hankel matrix,
above the 20 s creep term's singular values (~1e-6), and the DC gain comes out 1 % off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from fidelity_levels.ik import level_tip_jacobian
from fidelity_levels.reduced_time import ReducedTimeModel
from fidelity_levels.reduced_time.modes import bending_matrix
from softarm_fem.creep import creep_system
from softarm_fem.errors import SoftarmInputError

SV_FLOOR = 1e-9  # [-] Hankel singular values below this share of the largest are round-off or nonlinear residual
RECORD_CAP = 120.0  # [s] longest default record


@dataclass(frozen=True)
class LinearArm:
    """Discrete-time linear model of the arm at control period T about an operating point (u0, payload).

    State-space in chamber coordinates (the dynamic pose, expressed as the static-equivalent chamber pressures q
    whose static reduced-model tip is the arm's tip)::

        x_{k+1} = A x_k + B (u_k - u0)        (u_k: commanded pressures held over [t_k, t_{k+1}])
        q_k     = u0 + C x_k                  (at rest at u0: x = 0, q = u0)
        tip_k  ~= tip0 + J (q_k - u0)         (the static reduced map linearised at u0, payload)

    Attributes:
        period: T [s].
        a: A. Shape: (n, n) [-].
        b: B. Shape: (n, 6) [-] (per Pa of command, states scaled as chosen by the identification).
        c: C. Shape: (6, n) [Pa per state unit].
        u0: the operating command (the arm at rest there). Shape: (6,) [Pa].
        payload: the payload the model was identified at [kg].
        tip0: static reduced-model tip at u0. Shape: (3,) [m].
        jacobian: J = d tip / d q at u0. Shape: (3, 6) [m/Pa].
        hankel_singular_values: the singular values of the identification's Hankel matrix, largest first (empty
            for a model built by hand). Shape: (r,) [-].
    """

    period: float
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    u0: np.ndarray
    payload: float
    tip0: np.ndarray
    jacobian: np.ndarray
    hankel_singular_values: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def order(self) -> int:
        """n, the state dimension [-]."""
        return int(self.a.shape[0])

    def dc_gain(self) -> np.ndarray:
        """C (I - A)^-1 B, the steady-state pressure gain dq / du. Shape: (6, 6) [-]."""
        return self.c @ np.linalg.solve(np.eye(self.order) - self.a, self.b)

    def poles(self) -> np.ndarray:
        """The eigenvalues of A, z = exp(s T). Shape: (n,) complex [-]."""
        return np.linalg.eigvals(self.a)

    def simulate(self, commands: np.ndarray) -> np.ndarray:
        """q at t_1 .. t_K from rest at u0 under `commands` (K, 6) [Pa] (row k held over [t_k, t_{k+1}]).

        Returns:
            Shape (K, 6) [Pa].
        """
        u = np.asarray(commands, dtype=float) - self.u0
        x = np.zeros(self.order)
        out = np.empty_like(u)
        for k, du in enumerate(u):
            x = self.a @ x + self.b @ du
            out[k] = self.u0 + self.c @ x
        return out

    def tips(self, q: np.ndarray) -> np.ndarray:
        """Linearised tips tip0 + J (q - u0) of poses q (K, 6) [Pa]. Shape: (K, 3) [m]."""
        return self.tip0 + (np.asarray(q, dtype=float) - self.u0) @ self.jacobian.T


def default_record(model: ReducedTimeModel, u0: np.ndarray, payload: float) -> float:
    """Record length [s] of the identification: 1.5 times the slowest time constant of the model at u0.

    The slowest of the creep's time constants (the eigenvalues of the Prony system, `softarm_fem.creep`), the modes'
    decay times 1 / (zeta omega) at the operating point and the valve's time constant, times 1.5, at least 20
    control periods and at most `RECORD_CAP`. ERA needs the record to show each mode well above the data's residual,
    not to let it decay: with the default step the residual is ~1e-8 of the response, the slowest creep term's
    share of the Hankel matrix ~1e-6 once its time constant is covered.
    """
    times = [float(model.spec.actuation.time_constant)]
    material = model.spec.material
    if model.effects.creep and material.prony_moduli:
        a, _ = creep_system(material)
        times.append(float(1.0 / np.min(-np.linalg.eigvals(a).real)))
    if model.effects.inertia:
        omega, zeta = first_mode(model, u0, payload)
        times.append(float(np.max(1.0 / (zeta * omega))))
    return min(RECORD_CAP, max(1.5 * max(times), 20.0 * model.control_period))


def physical_order(model: ReducedTimeModel) -> int:
    """The state count of the model's linear part at sample instants [-]: 6 per chamber-wise filter state (the
    valve's lag, each command still in the dead time's delay line, each Prony term) and 8 for the modes (position
    and rate of the 4 bending coordinates). More states than this could only fit the model's nonlinearity."""
    e, act = model.effects, model.spec.actuation
    per_chamber = 0
    if e.lag:
        per_chamber += int(act.time_constant > 0.0) + math.ceil(act.dead_time / model.control_period - 1e-12)
    if e.creep:
        per_chamber += len(model.spec.material.prony_moduli)
    return 6 * per_chamber + (8 if e.inertia else 0)


def identify_linear_arm(
    model: ReducedTimeModel,
    u0: np.ndarray,
    payload: float,
    *,
    order: int | None = None,
    amplitude: float = 10.0,
    record: float | None = None,
    symmetric: bool = True,
) -> LinearArm:
    """The linear model of `model` at rest at `u0` with `payload`, by ERA on its own step responses.

    One batch of the model, reset at rest at u0: row 0 held at u0 (subtracted from the others: it captures any
    drift), then per chamber a step of +amplitude and, with `symmetric`, one of -amplitude (a chamber whose bounds
    leave room on one side only gets that side), run for `record` seconds. The dynamic pose q (sensor noise plays no
    part) gives the step responses S_k per Pa (the half difference of the two steps: their second-order terms
    cancel), the Markov parameters h_k = S_k - S_{k-1} = C A^(k-1) B, the block Hankel matrices H0 = [h_(i+j+1)]
    and H1 = [h_(i+j+2)], and from the SVD H0 = U S V^T truncated at n states the balanced realization
    A = S^-1/2 U^T H1 V S^-1/2, B = S^1/2 V^T[:, :6], C = U[:6] S^1/2 (states in Pa: B and C dimensionless; the
    observability and controllability Gramians of the Hankel horizons are both S).

    Creep: every Prony term is kept in the model (none is left as a drift for an estimator). A finite-order linear
    system is identified exactly from a record shorter than its slowest time constant (the Hankel matrix has its
    rank), and with the creep in the model its DC gain is the creep law's: at constant pressure P_e relaxes to p, the
    modes to their static targets, so dq/du = I at steady state (the 20 s term holds 4 % of it on the default arm).
    The default record (`default_record`, 31 s on the default arm) covers 1.5 times the slowest time constant.

    The operating point should be bent (b_1 + b_2 != 0, or with radial swing axes the tip off the vertical through
    the base): at a straight pose the modal frame is undefined and the model is not differentiable unless the
    in-plane and out-of-plane modes coincide.

    Args:
        model: the dynamic reduced model, pressure form (its state is replaced: it is reset here).
        u0: the operating command. Shape: (6,) [Pa], within `spec.pressure_bounds`.
        payload: [kg] >= 0.
        order: n, the state dimension [-] (None: the Hankel singular values above `SV_FLOOR` of the largest,
            capped at `physical_order(model)`; see `era`).
        amplitude: step size [Pa] > 0 (the identified model's relative error grows with its square, or linearly
            without `symmetric`: module docstring).
        record: [s] seconds of control periods simulated (None: `default_record`).
        symmetric: steps in both directions where the bounds allow (13 rows) rather than one (7 rows).

    Returns:
        The `LinearArm` at (u0, payload), with J and tip0 of the static reduced model in float64.

    Raises:
        SoftarmInputError: the tip form (it has no dynamic pose), u0 not (6,) within the bounds, a step that fits
            on neither side of u0, a payload, amplitude, record or order outside its range.
    """
    spec = model.spec
    if model.config.form != "pressure":
        raise SoftarmInputError(f"model form {model.config.form!r}: only the 'pressure' form has a dynamic pose q")
    p0 = np.asarray(u0, dtype=float)
    if p0.shape != (6,):
        raise SoftarmInputError(f"u0 must have shape (6,) [Pa], got {p0.shape}")
    p0 = spec.validate_pressures(p0)[0]
    m = float(payload)
    if not (math.isfinite(m) and m >= 0.0):
        raise SoftarmInputError(f"payload {payload!r} kg must be a finite number >= 0 kg")
    lower, upper = spec.pressure_bounds
    span = float(np.min(upper - lower))
    if not (math.isfinite(amplitude) and 0.0 < amplitude <= 0.5 * span):
        raise SoftarmInputError(f"amplitude {amplitude!r} Pa is outside (0, {0.5 * span:g}] Pa (half the range)")
    period = float(model.control_period)
    length = default_record(model, p0, m) if record is None else float(record)
    steps = math.ceil(length / period - 1e-9)
    if not (math.isfinite(length) and steps >= 8):
        raise SoftarmInputError(f"record {record!r} s must be finite and >= 8 control periods ({8 * period:g} s)")

    # the step rows: (chamber, signed size) per row after the reference row 0
    rows: list[tuple[int, float]] = []
    for i in range(6):
        up, down = p0[i] + amplitude <= upper[i], p0[i] - amplitude >= lower[i]
        if not (up or down):
            raise SoftarmInputError(
                f"a step of {amplitude / 1e3:g} kPa on chamber {i} fits on neither side of u0 = {p0[i] / 1e3:g} kPa "
                f"within [{lower[i] / 1e3:g}, {upper[i] / 1e3:g}] kPa"
            )
        rows += [(i, amplitude)] if up else []
        rows += [(i, -amplitude)] if down and (symmetric or not up) else []
    commands = np.tile(p0, (len(rows) + 1, 1))
    for r, (i, size) in enumerate(rows, start=1):
        commands[r, i] += size
    q = _pose_record(model, p0, commands, m, steps)  # (steps, rows + 1, 6)

    # step responses per Pa, the rows of a chamber averaged (sign-corrected): (steps, 6 outputs, 6 inputs)
    response = np.zeros((steps, 6, 6))
    count = np.zeros(6)
    for r, (i, size) in enumerate(rows, start=1):
        response[:, :, i] += (q[:, r] - q[:, 0]) / size
        count[i] += 1.0
    response /= count
    markov = np.diff(response, axis=0, prepend=np.zeros((1, 6, 6)))  # h_1 .. h_steps
    a, b, c, sv = era(markov, order=order, cap=physical_order(model))

    with torch.no_grad():
        tip, jac = level_tip_jacobian(
            model.static,
            torch.as_tensor(p0[None], dtype=torch.float64),
            torch.tensor([m], dtype=torch.float64),
        )
    return LinearArm(
        period=period,
        a=a,
        b=b,
        c=c,
        u0=p0,
        payload=m,
        tip0=tip[0].double().numpy(),
        jacobian=jac[0].double().numpy(),
        hankel_singular_values=sv,
    )


def era(
    markov: np.ndarray, *, order: int | None = None, cap: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Eigensystem Realization Algorithm on Markov parameters h_1 .. h_N (N, p, m): h_k = C A^(k-1) B.

    Block Hankel matrices of r = min(N // 3, 100) block rows (r p >= the order) and N - r block columns. The order
    is, unless given, the number of singular values above `SV_FLOOR` times the largest, at most `cap`. Not an
    energy share: the slow creep holds ~1e-11 of the Hankel matrix's energy (sum of squared singular values) but
    ~4 % of the DC gain, so a rule keeping 1 - 1e-6 of the energy drops it (on the default arm: 27 of 32 states, the
    DC gain 1 % off).

    Args:
        markov: h_1 .. h_N. Shape: (N, p, m), N >= 8.
        order: n (None: from the singular values, as above).
        cap: the largest automatic order (None: the Hankel rank bound).

    Returns:
        A (n, n), B (n, m), C (p, n) of the balanced realization, and the Hankel singular values (all of them).

    Raises:
        SoftarmInputError: an order outside [1, min(r p, (N - r) m)].
    """
    n_steps, p, m = markov.shape
    r = max(2, min(n_steps // 3, 100))
    c = n_steps - r
    h0 = np.block([[markov[i + j] for j in range(c)] for i in range(r)])
    h1 = np.block([[markov[i + j + 1] for j in range(c)] for i in range(r)])
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    bound = min(r * p, c * m)
    if order is None:
        n = max(1, int(np.count_nonzero(s > SV_FLOOR * s[0])))
        n = min(n, bound if cap is None else min(cap, bound))
    else:
        if not (isinstance(order, int | np.integer) and 1 <= order <= bound):
            raise SoftarmInputError(f"order {order!r} [-] must be an integer in [1, {bound}] (the Hankel rank bound)")
        n = int(order)
    root = np.sqrt(s[:n])
    un, vn = u[:, :n], vt[:n].T
    a = (un.T @ h1 @ vn) / root[:, None] / root[None, :]
    b = root[:, None] * vt[:n, :m]
    cc = u[:p, :n] * root[None, :]
    return a, b, cc, s


def modal_frequencies(linear: LinearArm) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies omega [rad/s] and damping ratios zeta [-] of the poles of A with positive imaginary part,
    from s = log(z) / T (unique below the Nyquist frequency pi / T). Each shape (k,), in increasing omega."""
    z = linear.poles()
    z = z[z.imag > 1e-12]
    s = np.log(z) / linear.period
    omega = np.abs(s)
    order = np.argsort(omega)
    return omega[order], (-s.real / omega)[order]


def first_mode(model: ReducedTimeModel, u0: np.ndarray, payload: float) -> tuple[np.ndarray, np.ndarray]:
    """The modal law's first mode at rest at u0 [Pa] (6,) with `payload` [kg]: omega [rad/s] and zeta [-], each
    shape (2,) (in-plane, out-of-plane)."""
    bmat = bending_matrix(model.spec, torch.float64)
    q0 = torch.as_tensor(np.asarray(u0, dtype=float)[None]) @ bmat.T
    with torch.no_grad():
        omega, zeta = model.law(q0, torch.tensor([float(payload)], dtype=torch.float64))
    return omega[0, :, 0].double().numpy(), zeta[0, :, 0].double().numpy()


def _pose_record(
    model: ReducedTimeModel, p0: np.ndarray, commands: np.ndarray, payload: float, steps: int
) -> np.ndarray:
    """q (chamber coordinates) of every row at t_1 .. t_steps under `commands` (R, 6) held from rest at p0.
    Shape: (steps, R, 6) [Pa]."""
    rows = commands.shape[0]
    start = torch.as_tensor(np.tile(p0, (rows, 1)), dtype=torch.float64)
    u = torch.as_tensor(commands, dtype=torch.float64)
    binv = torch.linalg.inv(bending_matrix(model.spec, torch.float64))
    out = np.empty((steps, rows, 6))
    with torch.no_grad():
        model.reset(start, torch.full((rows,), payload, dtype=torch.float64))
        for k in range(steps):
            model.step(u)
            out[k] = pose_in_chambers(model, binv).numpy()
    return out


def pose_in_chambers(model: ReducedTimeModel, binv: torch.Tensor | None = None) -> torch.Tensor:
    """The dynamic pose q of `model` in chamber coordinates (B, 6) [Pa]: `pose @ inverse(bending_matrix).T`, or the
    effective pressures where the inertia is off (then the tip is the static map there)."""
    if not model.effects.inertia:
        return model.effective.double()
    if binv is None:
        binv = torch.linalg.inv(bending_matrix(model.spec, torch.float64))
    return model.pose.double() @ binv.T


__all__ = [
    "RECORD_CAP",
    "SV_FLOOR",
    "LinearArm",
    "default_record",
    "era",
    "first_mode",
    "identify_linear_arm",
    "modal_frequencies",
    "physical_order",
    "pose_in_chambers",
]
