"""The readers of an arm read from a file: an angle encoder per revolute joint, a linear scale
per prismatic joint, in chain order (:mod:`armcal.models.encoder` for the readers' model).

The scenario's ``[encoder]`` section applies to every reader of its kind: every angle encoder
gets the counts, read noise, graduation harmonics and eccentricity (amplitudes and phases
drawn per encoder, in chain order, as the paper arm's three are); every linear scale the
column's resolution and noise. A prismatic joint's scale error is the world's
(:class:`armcal.models.chain.geometry.ChainErrors`), not its reader's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.calib.units import ARCSEC

from ..encoder import AngleEncoder, LinearScale, harmonic_terms, spectrum_harmonics


@dataclass(frozen=True, eq=False)
class ChainEncoders:
    """readers: one AngleEncoder (revolute) or LinearScale (prismatic) per joint.

    A reading of joints q (..., n) is ``quantise(q + e(q) + noise)`` reader by reader (the
    readers' own model), computed for all joints at once: the systematic error
    ``e_j = sum_k a_jk sin(k q_j + phi_jk)``, then one standard normal draw per noisy reader
    (in chain order, for every leading index), then each reader's quantisation step."""

    readers: tuple

    def __post_init__(self):
        idx, ks, amps, phs = [], [], [], []
        for j, r in enumerate(self.readers):
            if isinstance(r, AngleEncoder):
                idx += [j] * len(r.harmonics)
                ks += list(r.harmonics)
                amps += list(r.amplitudes)
                phs += list(r.phases)
        n = len(self.readers)
        noise = np.array([r.noise for r in self.readers], float)
        step = np.array([r.step if isinstance(r, AngleEncoder) else r.resolution
                         for r in self.readers], float)
        terms = (np.array(idx, int), np.array(ks, float), np.array(amps), np.array(phs))
        for k, v in (("_terms", terms), ("_noise", noise), ("_step", step), ("_n", n)):
            object.__setattr__(self, k, v)

    @property
    def angles(self) -> tuple[AngleEncoder, ...]:
        return tuple(r for r in self.readers if isinstance(r, AngleEncoder))

    @property
    def exact(self) -> bool:
        """No systematic error (noise and quantisation only)."""
        return all(not any(e.amplitudes) for e in self.angles)

    def systematic(self, joints) -> np.ndarray:
        """e(q) (..., n) [rad; 0 for prismatic joints] at joints (..., n)."""
        q = np.asarray(joints, dtype=float)
        idx, ks, amps, phs = self._terms
        e = np.zeros(q.shape)
        if len(idx):
            vals = amps * np.sin(ks * q[..., idx] + phs)
            # summed term by term in order, as a loop over idx would (bit for bit), in C
            np.add.at(np.moveaxis(e, -1, 0), idx, np.moveaxis(vals, -1, 0))
        return e

    def read(self, joints, rng: np.random.Generator | None):
        """Measured joints (..., n) from ideal joints (..., n) (class docstring)."""
        q = np.asarray(joints, dtype=float)
        return self.read_with(q, self.draw_noise(q.shape[:-1], rng))

    def draw_noise(self, shape: tuple, rng: np.random.Generator | None) -> np.ndarray:
        """Standard normal draws (*shape, n) of the readers' noise, in the order :meth:`read`
        draws them (one block for the noisy readers; zeros for readers without noise)."""
        z = np.zeros((*shape, self._n))
        noisy = np.flatnonzero(self._noise > 0)
        if rng is not None and len(noisy):
            z[..., noisy] = rng.standard_normal((*shape, len(noisy)))
        return z

    def read_with(self, joints, z) -> np.ndarray:
        """Measured joints (..., n) from ideal joints (..., n) and draws ``z`` (..., n)."""
        q = np.asarray(joints, dtype=float)
        x = q + self.systematic(q)
        noisy = np.flatnonzero(self._noise > 0)
        if len(noisy):
            x[..., noisy] += self._noise[noisy] * np.asarray(z, dtype=float)[..., noisy]
        s = self._step
        return np.where(s > 0, np.round(x / np.where(s > 0, s, 1.0)) * s, x)

    def true_from_reading(self, measured):
        """Ideal joints whose noise-free readings are ``measured`` (..., n) (fixed point)."""
        r = np.asarray(measured, dtype=float)
        q = r.copy()
        for _ in range(8):
            q = r - self.systematic(q)
        return q

    def describe(self, names) -> dict:
        """JSON-ready description per joint name, in file units (arcsec, um)."""
        out = {}
        for name, r in zip(names, self.readers, strict=True):
            if isinstance(r, AngleEncoder):
                out[name] = {"counts_per_rev": r.counts_per_rev,
                             "noise_arcsec": r.noise / ARCSEC, "harmonics": list(r.harmonics),
                             "amplitudes_arcsec": [a / ARCSEC for a in r.amplitudes],
                             "phases_rad": list(r.phases)}
            else:
                out[name] = {"resolution_um": r.resolution * 1e6, "noise_um": r.noise * 1e6}
        return out


def angle_encoder(cfg, rng: np.random.Generator) -> AngleEncoder:
    """One angle encoder of an :class:`armcal.scenarios.schema.EncoderConfig` (eccentricity
    phase, then each graduation harmonic's amplitude and phase, from ``rng``)."""
    ks, amps, phs = harmonic_terms(cfg, rng)
    return AngleEncoder(cfg.counts_per_rev, cfg.read_noise_arcsec * ARCSEC, tuple(ks),
                        tuple(amps), tuple(phs))


def draw_chain_encoders(cfg, kinds, rng: np.random.Generator, spectrum=None,
                        spectrum_rng: np.random.Generator | None = None) -> ChainEncoders:
    """The readers of joints of ``kinds`` ("revolute" / "prismatic", chain order), and, if
    given, a graduation spectrum ((:class:`armcal.scenarios.schema.SpectrumConfig`, RMS
    [arcsec] per angle encoder), :func:`armcal.models.encoder.spectrum_harmonics`) drawn from
    ``spectrum_rng`` after every encoder's own harmonics (so adding it changes no other draw)."""
    scale = LinearScale(cfg.column_resolution_um * 1e-6, cfg.column_noise_um * 1e-6)
    readers = [angle_encoder(cfg, rng) if k == "revolute" else scale for k in kinds]
    if spectrum is not None:
        rms = iter(spectrum[1])
        readers = [angle_encoder_with(r, spectrum_harmonics(spectrum[0], next(rms) * ARCSEC,
                                                            spectrum_rng))
                   if isinstance(r, AngleEncoder) else r for r in readers]
    return ChainEncoders(tuple(readers))


def angle_encoder_with(enc: AngleEncoder, extra) -> AngleEncoder:
    """``enc`` with the harmonics ``extra`` (orders, amplitudes, phases) appended."""
    ks, amps, phs = extra
    return AngleEncoder(enc.counts_per_rev, enc.noise, enc.harmonics + tuple(ks),
                        enc.amplitudes + tuple(amps), enc.phases + tuple(phs))
