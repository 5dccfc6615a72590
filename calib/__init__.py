"""armcal.calib: kinematic models, residuals, calibrators and identifiability (pure math).

``calib`` imports neither ``models`` nor ``sim``: it takes nominal parameters as input so it
serves real-arm data as well as simulated data.
"""

from .errors import ArmcalError, RankDeficientError
from .models import MODELS, KinematicModel, get_model, paper_order
from .parameters import Parameter

__all__ = [
    "ArmcalError",
    "RankDeficientError",
    "MODELS",
    "KinematicModel",
    "get_model",
    "paper_order",
    "Parameter",
]
