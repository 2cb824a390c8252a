"""Machine parts for shapeclone: a seeded source of non-star-shaped parts with through holes, the genus
and shape-diameter descriptors, a genus quality control and a topology report section.

Registered through entry points only (pyproject.toml); docs/tutorial-plugin.md builds it step by step.
"""

from __future__ import annotations

from .descriptors import Genus, ShapeDiameter, genus, inward_ray_lengths
from .quality import GenusCheck
from .report import TopologySection
from .source import PartsSource

__all__ = ["Genus", "GenusCheck", "PartsSource", "ShapeDiameter", "TopologySection", "genus", "inward_ray_lengths"]
