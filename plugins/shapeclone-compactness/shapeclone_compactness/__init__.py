"""Compactness, as a separately installable shapeclone descriptor plugin.

This package is also the worked example of docs/plugins.md: it imports only the public core API and
registers itself through the ``shapeclone.descriptors`` entry-point group.
"""

from __future__ import annotations

import math

from pydantic import Field

from shapeclone import Descriptor, Shape
from shapeclone.interfaces import Params as _Params


class Compactness(Descriptor):
    """Compactness C = 36 pi V^2 / A^3 (1 for a sphere, smaller otherwise).

    The Sand Atlas's "Compactness" column; it equals the cube of the true sphericity
    pi^(1/3) (6V)^(2/3) / A. ``power`` returns C^(1/power) instead (power = 3 gives sphericity).
    """

    columns = {"compactness": "-"}

    class Params(_Params):
        power: float = Field(1.0, gt=0, description="return C**(1/power); 1 gives the Sand Atlas compactness")

    def compute(self, shape: Shape) -> dict[str, float]:
        c = 36.0 * math.pi * shape.volume**2 / shape.area**3
        return {"compactness": c ** (1.0 / self.params.power)}
