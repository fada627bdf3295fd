"""Printed values of Baldwin (2010) Tables 4.2 and 4.3 (copied from the thesis CSVs vendored in
tests/data/; tests/test_impulsive.py checks they still agree), and the settings under which
the printed Table 4.2 is reproduced.

Findings (see `impulsive.circular_impulse_thesis_model` and tests/test_impulsive.py):

* With R_ref = 6378 km for both the orbit radius and the EI radius (the project
  convention) the transfer apogee for (-1 deg, 7879.5 m/s) is 339.657 km (WGS-84 μ) or
  339.637 km (thesis μ 398601.2 km^3/s^2), so the 340 km row has NO impulsive solution with
  either μ; rows 200-330 km agree to <= 0.55 m/s in ΔV and <= 0.57 deg in δ.
* The printed table (including a valid 340 km row with δ = -2.357 deg) is reproduced to
  ~0.1 m/s and ~0.02 deg if the EI radius is 137 m larger, 6378.137 + 120 km (as if the
  WGS-84 equatorial radius had been used for EI while the orbit radius used 6378 km):
  the apogee is then 340.02 km.  Its ΔT_E column is reproduced to a few seconds when, in
  addition, the eccentric anomaly (2.18) is the principal value of atan (see
  `circular_impulse_thesis_model`); the true flight times are 511 s at 200 km rising to
  ~1830 s at the limit.
"""
from __future__ import annotations

# Table 4.2: EI fpa -1 deg, speed 7879.5 m/s, EI altitude 120 km.
# (initial altitude km, ΔV km/s, δ deg, ΔT_E s)
TABLE_4_2 = [
    (200, 0.1655, -89.41, 510),
    (210, 0.1650, -87.36, 3261),
    (220, 0.1639, -85.28, 3322),
    (230, 0.1621, -83.15, 3383),
    (240, 0.1597, -80.93, 3445),
    (250, 0.1566, -78.58, 3508),
    (260, 0.1527, -76.07, 3573),
    (270, 0.1481, -73.31, 3641),
    (280, 0.1427, -70.22, 3712),
    (290, 0.1363, -66.65, 3787),
    (300, 0.1288, -62.39, 3868),
    (310, 0.1201, -57.02, 3958),
    (320, 0.1099, -49.70, 4062),
    (330, 0.0976, -38.19, 4195),
    (340, 0.0824, -2.357, 4493),
    (350, 0.0881, 0.0, 4511),
    (360, 0.0940, 0.0, 4511),
    (370, 0.0998, 0.0, 4511),
    (380, 0.1057, 0.0, 4511),
    (390, 0.1115, 0.0, 4511),
]
TABLE_4_2_EI = {"speed_mps": 7879.5, "fpa_deg": -1.0}

# Table 4.3: (EI fpa deg, EI speed m/s as printed, apogee altitude km as printed,
#             EI speed m/s by exact conversion of the ft/s targeting values)
TABLE_4_3 = [
    (-0.805, 7884.66, 338, 25868.52 * 0.3048),
    (-1.0, 7879.5, 340, 7879.5),
    (-1.6, 7863.87, 364, 25800.48 * 0.3048),
]

# EI altitude (relative to R_ref = 6378 km) under which the printed Table 4.2 is reproduced
THESIS_MODEL_EI_ALTITUDE_OFFSET_M = 137.0
