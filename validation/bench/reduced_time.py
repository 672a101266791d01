"""`softarm bench` entry of the dynamic reduced model: control steps per second of a large batch."""

from __future__ import annotations

from collections.abc import Callable

import torch

from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import ModalLaw, ReducedTimeConfig, ReducedTimeModel
from softarm_fem.spec import default_arm
from validation.bench.rates import best_rate


def bench_reduced_time(quick: bool) -> dict[str, float]:
    """`reduced_time_steps_per_s`: control steps per second of the dynamic reduced model (batch 4,096, float32 torch,
    CPU, every effect on, default structure: one static-map call per step), on the session's torch threads
    (`softarm --threads`, default 1); `reduced_time_radial_steps_per_s`: the same with the radial swing axes (a PCC
    tip per step more); `reduced_time_static_tips_per_s`: the static map alone on the same batch, the ceiling a
    model that calls it once per step can reach.

    The static map is a fresh `ReducedModel` (its cost does not depend on the fitted values), the law a nominal one.
    """
    spec = default_arm()
    static = ReducedModel(spec)
    law = ModalLaw(float(spec.pressure_bounds[1].max()), modes=2)
    model = ReducedTimeModel(static, law)
    radial = ReducedTimeModel(static, law, ReducedTimeConfig(swing_axes="radial"))
    batch = 4096
    g = torch.Generator().manual_seed(0)
    lower, upper = (torch.as_tensor(b, dtype=torch.float32) for b in spec.pressure_bounds)
    commands = [lower + torch.rand(batch, 6, generator=g) * (upper - lower) for _ in range(8)]
    payload = torch.rand(batch, generator=g) * 0.3
    state = {"k": 0}

    def stepper(m: ReducedTimeModel) -> Callable[[], None]:
        def step() -> None:
            m.step(commands[state["k"] % len(commands)])
            state["k"] += 1

        return step

    repeats = 3 if quick else 5
    with torch.no_grad():
        for m in (model, radial):
            m.reset(commands[-1], payload, torch.Generator().manual_seed(0))
        steps = best_rate(stepper(model), batch, repeats=repeats)
        radial_steps = best_rate(stepper(radial), batch, repeats=repeats)
        static_rate = best_rate(lambda: static.tip_position_torch(commands[0], payload), batch, repeats=repeats)
    return {
        "reduced_time_steps_per_s": steps,
        "reduced_time_radial_steps_per_s": radial_steps,
        "reduced_time_static_tips_per_s": static_rate,
        "reduced_time_substeps_per_step": float(model.substeps),
    }


__all__ = ["bench_reduced_time"]
