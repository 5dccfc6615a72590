"""Encoder model: angle encoders on joints 1..3 and the column's linear scale.

An angle reading is ``quantise(theta + e(theta) + noise)`` with the systematic error
``e(theta) = sum_k a_k sin(k theta + phi_k)`` (graduation harmonics; the first harmonic is a
single read head's eccentricity), read noise normal with standard deviation ``noise`` and a
quantisation step of one count. The column reading is ``quantise(d0 + noise)`` where d0 is
the ideal scale reading (the column's scale error is geometry: see models.geometry).
All values SI (rad, m).

The graduation *spectrum* (:func:`spectrum_harmonics`, scenario section ``encoder_spectrum``)
adds many harmonics with random amplitudes decaying with their order; they are entries of
the same harmonic list. A reading's random part can be drawn first (:meth:`EncoderSet.draw_noise`)
and applied later (:meth:`EncoderSet.read_with`) -- bit for bit what :meth:`EncoderSet.read`
does in one go -- so that a reader's input can be changed after the draw (joint play).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.calib.units import ARCSEC


@dataclass(frozen=True)
class AngleEncoder:
    counts_per_rev: int  # 0 = no quantisation
    noise: float  # [rad] standard deviation
    harmonics: tuple[int, ...] = ()
    amplitudes: tuple[float, ...] = ()  # [rad]
    phases: tuple[float, ...] = ()  # [rad]

    @property
    def step(self) -> float:
        return 2 * np.pi / self.counts_per_rev if self.counts_per_rev else 0.0

    def systematic(self, theta):
        """e(theta) [rad], any shape."""
        theta = np.asarray(theta, dtype=float)
        e = np.zeros_like(theta)
        for k, a, p in zip(self.harmonics, self.amplitudes, self.phases, strict=True):
            e = e + a * np.sin(k * theta + p)
        return e

    def read(self, theta, rng: np.random.Generator | None):
        """Readings for true angles ``theta`` (draws noise from ``rng`` when given)."""
        z = None
        if rng is not None and self.noise > 0:
            z = rng.standard_normal(np.shape(theta))
        return self.read_with(theta, z)

    def read_with(self, theta, z):
        """Readings for true angles ``theta`` with standard normal draws ``z`` (same shape, or
        None: no noise)."""
        x = np.asarray(theta, dtype=float) + self.systematic(theta)
        if z is not None and self.noise > 0:
            x = x + self.noise * z
        if self.step:
            x = np.round(x / self.step) * self.step
        return x

    def true_from_reading(self, reading):
        """Angle whose noise-free, unquantised reading is ``reading`` (fixed point)."""
        r = np.asarray(reading, dtype=float)
        theta = r.copy()
        for _ in range(8):
            theta = r - self.systematic(theta)
        return theta


@dataclass(frozen=True)
class LinearScale:
    resolution: float  # [m], 0 = no quantisation
    noise: float  # [m] standard deviation

    def read(self, d0, rng: np.random.Generator | None):
        z = None
        if rng is not None and self.noise > 0:
            z = rng.standard_normal(np.shape(d0))
        return self.read_with(d0, z)

    def read_with(self, d0, z):
        """Readings for true travel ``d0`` with standard normal draws ``z`` (or None)."""
        x = np.asarray(d0, dtype=float)
        if z is not None and self.noise > 0:
            x = x + self.noise * z
        if self.resolution:
            x = np.round(x / self.resolution) * self.resolution
        return x

    def true_from_reading(self, reading):
        return np.asarray(reading, dtype=float)


@dataclass(frozen=True)
class EncoderSet:
    """The four readers: column scale and three angle encoders."""

    column: LinearScale
    angles: tuple[AngleEncoder, AngleEncoder, AngleEncoder]

    @property
    def exact(self) -> bool:
        """No systematic error (noise and quantisation only)."""
        return all(not any(e.amplitudes) for e in self.angles)

    @property
    def readers(self) -> tuple:
        """The readers in joint order (column scale, angle encoders)."""
        return (self.column, *self.angles)

    def read(self, joints, rng: np.random.Generator | None):
        """Measured joints (..., 4) from ideal joints (..., 4)."""
        return self.read_with(joints, self.draw_noise(np.shape(joints)[:-1], rng))

    def draw_noise(self, shape: tuple, rng: np.random.Generator | None) -> np.ndarray:
        """Standard normal draws (*shape, 4) of the readers' noise, in the order :meth:`read`
        draws them (reader by reader; zeros for readers without noise)."""
        z = np.zeros((*shape, len(self.readers)))
        if rng is None:
            return z
        for i, r in enumerate(self.readers):
            if r.noise > 0:
                z[..., i] = rng.standard_normal(shape)
        return z

    def read_with(self, joints, z):
        """Measured joints (..., 4) from ideal joints (..., 4) and draws ``z`` (..., 4)."""
        q = np.asarray(joints, dtype=float)
        z = np.asarray(z, dtype=float)
        out = np.empty_like(q)
        for i, r in enumerate(self.readers):
            out[..., i] = r.read_with(q[..., i], z[..., i])
        return out

    def true_from_reading(self, measured):
        """Ideal joints whose noise-free readings are ``measured`` (..., 4)."""
        m = np.asarray(measured, dtype=float)
        out = np.empty_like(m)
        out[..., 0] = self.column.true_from_reading(m[..., 0])
        for i, e in enumerate(self.angles):
            out[..., i + 1] = e.true_from_reading(m[..., i + 1])
        return out

    def describe(self) -> dict:
        """JSON-ready description in file units (arcsec, um)."""
        return {
            "column": {
                "resolution_um": self.column.resolution * 1e6,
                "noise_um": self.column.noise * 1e6,
            },
            "angles": [
                {
                    "counts_per_rev": e.counts_per_rev,
                    "noise_arcsec": e.noise / ARCSEC,
                    "harmonics": list(e.harmonics),
                    "amplitudes_arcsec": [a / ARCSEC for a in e.amplitudes],
                    "phases_rad": list(e.phases),
                }
                for e in self.angles
            ],
        }


def spectrum_harmonics(cfg, rms: float, rng: np.random.Generator):
    """(orders, amplitudes [rad], phases [rad]) of one encoder's graduation spectrum
    (:class:`armcal.scenarios.schema.SpectrumConfig`): per order k the two quadrature
    components are normal with standard deviation s_k proportional to k^-decay, scaled so
    that the expected mean square of the error curve over a revolution, sum s_k^2, is
    ``rms``^2 [rad]; as ``A sin(k theta + phi)`` with A = hypot and phi the phase."""
    ks = np.arange(cfg.min_harmonic, cfg.max_harmonic + 1)
    if rms <= 0 or not len(ks):
        return (), (), ()
    w = ks.astype(float) ** -cfg.decay
    s = rms * w / np.sqrt(np.sum(w**2))
    c = s[:, None] * rng.standard_normal((len(ks), 2))  # sin and cos components
    amp, phase = np.hypot(c[:, 0], c[:, 1]), np.arctan2(c[:, 1], c[:, 0])
    return tuple(int(k) for k in ks), tuple(float(a) for a in amp), tuple(
        float(p) for p in phase)


def harmonic_terms(cfg, rng: np.random.Generator) -> tuple[list, list, list]:
    """(orders, amplitudes [rad], phases [rad]) of one angle encoder's systematic error from
    an :class:`armcal.scenarios.schema.EncoderConfig`: the eccentricity (order 1, its phase
    drawn), then each graduation harmonic (amplitude and phase drawn), in that order from
    ``rng``."""
    ks, amps, phs = [], [], []
    if cfg.eccentricity_arcsec > 0:
        ks.append(1)
        amps.append(cfg.eccentricity_arcsec * ARCSEC)
        phs.append(float(rng.uniform(0, 2 * np.pi)))
    if cfg.graduation_arcsec > 0:
        for k in cfg.graduation_harmonics:
            ks.append(int(k))
            amps.append(float(cfg.graduation_arcsec * ARCSEC * rng.standard_normal()))
            phs.append(float(rng.uniform(0, 2 * np.pi)))
    return ks, amps, phs


def draw_encoders(cfg, rng: np.random.Generator, spectrum=None,
                  spectrum_rng: np.random.Generator | None = None) -> EncoderSet:
    """Encoders from a :class:`armcal.scenarios.schema.EncoderConfig` (harmonics from ``rng``)
    and, if given, a graduation spectrum (:class:`armcal.scenarios.schema.SpectrumConfig`,
    its per-joint RMS already resolved to one value per angle encoder in ``spectrum[1]``)
    drawn from ``spectrum_rng``."""
    angles = []
    for j in range(3):
        ks, amps, phs = harmonic_terms(cfg, rng)
        if spectrum is not None:
            sk, sa, sp = spectrum_harmonics(spectrum[0], spectrum[1][j] * ARCSEC, spectrum_rng)
            ks, amps, phs = ks + list(sk), amps + list(sa), phs + list(sp)
        angles.append(
            AngleEncoder(
                cfg.counts_per_rev,
                cfg.read_noise_arcsec * ARCSEC,
                tuple(ks),
                tuple(amps),
                tuple(phs),
            )
        )
    column = LinearScale(cfg.column_resolution_um * 1e-6, cfg.column_noise_um * 1e-6)
    return EncoderSet(column, tuple(angles))
