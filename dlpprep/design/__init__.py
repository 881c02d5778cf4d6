"""Design stage: scaffold architectures (level-set lattices) and the objects they fill."""

from dlpprep.design.architecture import Design, design_scaffold
from dlpprep.design.lattices import LATTICES

__all__ = ["LATTICES", "Design", "design_scaffold"]
