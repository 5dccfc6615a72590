"""Model specs ``BASE[:TERM,...]`` -> models: the one entry point, :func:`get_model`."""

from __future__ import annotations

from .kinematics.models import MODELS
from .terms.model import model_from_spec


def get_model(spec: str, arm=None):
    """The model of a spec ``BASE[:TERM,...]``: BASE one of rpy, rpy+, dh, mdh, poe (the
    geometric :class:`calib.kinematics.models.KinematicModel` itself when there are no terms),
    terms as
    in :mod:`calib.terms.model` (a :class:`calib.terms.model.TermModel`). ArmcalError otherwise,
    listing
    the valid bases and terms. ``arm``: an :class:`calib.kinematics.arm.ArmDescription`, whose
    models (:mod:`calib.kinematics.general`) are then meant; None: the built-in 1P3R arm."""
    if arm is None and isinstance(spec, str) and spec in MODELS:
        return MODELS[spec]
    return model_from_spec(spec, arm)
