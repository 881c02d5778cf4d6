"""Design stage: scaffold architectures (level-set lattices) and the objects they fill."""

from dlpprep.design.architecture import ARCHITECTURES, Design, design_scaffold

__all__ = ["ARCHITECTURES", "Design", "design_scaffold"]
