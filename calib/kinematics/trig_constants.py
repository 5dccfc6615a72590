"""The constants of the fdlibm sin/cos of :mod:`calib.kinematics.trig`, shared by its compiled
form and the numpy twin (:mod:`calib.kinematics.fk_numpy`) without importing numba."""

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
