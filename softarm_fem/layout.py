"""The chamber layout of a module as a linear map: chamber lengths from the PCC arc state.

Its own module because both the PCC kinematics and the section properties (the arc length's share of each chamber)
need it, and the kinematics imports the sections through the chamber law.
"""

from __future__ import annotations

import numpy as np

from .spec import ArmSpec


def length_matrix(spec: ArmSpec, segment: int) -> np.ndarray:
    """M (3, 3) with l = M @ (s, a, c) for module `segment`."""
    seg = spec.segments[segment]
    b = seg.chamber_offset
    return np.array([[1.0, -b * np.cos(al), -b * np.sin(al)] for al in seg.chamber_angles])


__all__ = ["length_matrix"]
