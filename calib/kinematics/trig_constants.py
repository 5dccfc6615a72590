"""The constants and the arithmetic of the fdlibm sin/cos of :mod:`calib.kinematics.trig`,
shared by its compiled form and the numpy twin (:mod:`calib.kinematics.fk_numpy`) without
importing numba."""

import numpy as np

#: largest |x| for which :func:`sincos` is accurate (|k| < 2^16, far inside the exact range)
MAX_ARGUMENT = 1.0e5

TWO_OVER_PI = 6.36619772367581382433e-01
PIO2_HI = 1.57079632673412561417e00  # first 33 bits of pi/2
PIO2_LO = 6.07710050650619224932e-11  # pi/2 - PIO2_HI

S1 = -1.66666666666666324348e-01
S2 = 8.33333333332248946124e-03
S3 = -1.98412698298579493134e-04
S4 = 2.75573137070700676789e-06
S5 = -2.50507602534068634195e-08
S6 = 1.58969099521155010221e-10

C1 = 4.16666666666666019037e-02
C2 = -1.38888888888741095749e-03
C3 = 2.48015872894767294178e-05
C4 = -2.75573143513906633035e-07
C5 = 2.08757232129817482790e-09
C6 = -1.13596475577881948265e-11


def reduced(x):
    """(k, sin r, cos r) of ``x = k pi/2 + r``, |r| <= pi/4: the Cody-Waite reduction and
    fdlibm's kernels, for a float or an array (plain arithmetic: :mod:`calib.kinematics.trig`
    compiles it, the numpy twin runs it on arrays, the same operations in the same order)."""
    k = np.rint(x * TWO_OVER_PI)
    r = (x - k * PIO2_HI) - k * PIO2_LO
    z = r * r
    # fdlibm __kernel_sin(r, 0)
    v = z * r
    ps = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))
    sr = r + v * (S1 + z * ps)
    # fdlibm __kernel_cos(r, 0) (musl form, compensated 1 - z/2)
    w2 = z * z
    pc = z * (C1 + z * (C2 + z * C3)) + w2 * w2 * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    cr = w + (((1.0 - w) - hz) + z * pc)
    return k, sr, cr
