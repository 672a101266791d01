"""The dynamic reduced model: the arm in time at its control period, batched in torch, calibrated on FE transients.

Per control period T (one command u held, `substeps` sub-intervals of h = T / substeps, as the FE time plant):

1. **Valve + tube** (`inputs.TorchActuation`, the exact closed form of `softarm_fem.actuation`): chamber pressure
   p from u through the dead time, the rate limit and the first-order lag.
2. **Creep** (`inputs.TorchCreep`, the exact discretisation of `softarm_fem.creep`): effective pressures P_e at
   the sub-interval ends, for p linear between them.
3. **Inertia: damped modes per swing direction** (`modes`, `model`). In the default `pressure` form the modes
   move the modules' bending pressures (module coordinates: mean and bending x, y per module,
   `modes.bending_matrix`); the means follow P_e at once (the axial modes are far above the control rate). Along
   each direction d (in-plane and out-of-plane, `config.SWING_AXES`: by default along the modules' bending
   vectors b_1 + b_2 and across it; `radial`: along the tip's horizontal line from the base and across it) the two
   modules' bending coordinates are y = V eta, V = [[1, 1], [r_1, r_2]] (the first and the second bending mode),

       eta_j'' + 2 zeta_dj omega_dj eta_j' + omega_dj^2 (eta_j - V^-1 b_d(P_e)) = 0

   with P_e held over each sub-interval at its end value (as the FE reference), integrated exactly
   (`modes.propagator`), and the tip is the static reduced map at the dynamic pose, x = x_s(q, m): one static call
   per control step. Since the tip stays on the manifold of static poses, a large swing curls the arm as a larger
   pressure would. The `tip` form instead moves the tip about x_s(P_e, m) in a radial / tangential / vertical frame
   (one linear oscillator per axis). omega and zeta come from `modes.ModalLaw`: FE eigenfrequencies regressed on the
   pose and payload, corrected and completed (damping, second mode) by the transients.
4. **Sensor** (`sensor.TorchTipSensor`): the newest tick's sample after the latency, interpolated from the tips
   recorded at the sub-interval ends (between control instants they are interpolated along the period's path of q
   or P_e, so the static map is called once per step), plus noise from a `torch.Generator`.

Domain randomisation: `reset(..., variation=RowVariation(...))` gives each row its own actuation time constant,
factor on the Prony moduli (an exact propagator per row: the moduli also set the creep's time scales) and sensor
noise standard deviation; the same generator state gives the same standard-normal draws.

Every effect switches off as in `fidelity_levels.time_fe.Effects`; with all of them off a step is the static
reduced model at the command, exactly. Calibration: `fit.fit_reduced_time` (FE transients and eigen-analyses on an
executor, then least squares through the differentiable model). Artifact: `artifact` (metadata.json recording the
static artifact it builds on). docs/modelling.md ("The dynamic reduced model") reports the fit.

Modules: `config`, `inputs`, `sensor`, `modes`, `model`, `transients`, `fit`, `artifact`.
"""

from .artifact import ARTIFACT_FORMAT, REDUCED_TIME_ARTIFACT, read_metadata
from .config import FORMS, SWING_AXES, ReducedTimeConfig, ReducedTimeFitConfig, RowVariation
from .fit import ReducedTimeReport, TransientData, fit_reduced_time, rollout, trajectory_errors
from .inputs import TorchActuation, TorchCreep
from .model import ReducedTimeModel
from .modes import ModalLaw
from .sensor import TorchTipSensor
from .transients import Transient, TransientDesign, design_transients, simulate_transient, solve_eigen

__all__ = [
    "ARTIFACT_FORMAT",
    "FORMS",
    "REDUCED_TIME_ARTIFACT",
    "SWING_AXES",
    "ModalLaw",
    "ReducedTimeConfig",
    "ReducedTimeFitConfig",
    "ReducedTimeModel",
    "ReducedTimeReport",
    "RowVariation",
    "TorchActuation",
    "TorchCreep",
    "TorchTipSensor",
    "Transient",
    "TransientData",
    "TransientDesign",
    "design_transients",
    "fit_reduced_time",
    "read_metadata",
    "rollout",
    "simulate_transient",
    "solve_eigen",
    "trajectory_errors",
]
