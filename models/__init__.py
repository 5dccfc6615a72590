"""armcal.models: the arm and artifacts as data (nominal geometry, errors, compliance)."""

from .nominal import PAPER_ARM, joint_ranges, nominal_parameters

__all__ = ["PAPER_ARM", "joint_ranges", "nominal_parameters"]
