"""The sensors a bench reads the two outputs with: their random errors (1 σ per sample).

The reasoning behind each value (the sensor classes, the transmitter, the saturation slope) is in
:mod:`refrig.benchmark.noise`, which builds its named noise levels from these numbers. They sit
in the plant layer because they describe the plant's measurements, and both the benchmark (which
adds the noise) and the estimators of ``refrig.control`` (which are designed for it) read
them: :data:`SENSOR_SIGMA` is the ``sensor`` level and the default measurement noise of the
RMPC's Kalman filter.
"""

from __future__ import annotations

import math

__all__ = [
    "DTSAT_DP_K_PA",
    "PRESSURE_SIGMA_PA",
    "PT100_SIGMA_C",
    "SENSOR_SIGMA",
    "SURFACE_SIGMA_K",
    "superheat_sigma_K",
]

#: Random error of the Pt100 class-A sensor and its transmitter on Tsec_evap_out, °C (1 σ: the
#: transmitter's ±0.1 K bound read as 2 σ).
PT100_SIGMA_C = 0.05
#: Random error of the evaporator pressure transducer, Pa (0.05 % of a 0-10 bar span).
PRESSURE_SIGMA_PA = 500.0
#: Slope of R404A's dew temperature against pressure at the operating point's evaporating
#: pressure (1.62 bar, -35.2 °C), K/Pa (CoolProp; ``tests/test_noise.py`` recomputes it).
DTSAT_DP_K_PA = 14.2e-5
#: Random error of the clamp-on surface sensor on the suction pipe, K.
SURFACE_SIGMA_K = 0.07


def superheat_sigma_K(pressure_sigma_Pa: float = PRESSURE_SIGMA_PA,
                      dTsat_dp_K_Pa: float = DTSAT_DP_K_PA,
                      surface_sigma_K: float = SURFACE_SIGMA_K) -> float:
    """σ of the superheat computed from a pressure transducer and a surface sensor, K.

    ``TSH = T_surface - T_sat(p)``; the two errors are independent, so their variances add:
    ``sqrt((dT_sat/dp σp)² + σ_surface²)``.
    """
    return math.hypot(dTsat_dp_K_Pa * pressure_sigma_Pa, surface_sigma_K)


#: σ per sample of the sensor level on (Tsec_evap_out °C, TSH K): the Pt100's and the superheat's
#: (rounded to 0.01 K), the ``sensor`` level of :mod:`refrig.benchmark.noise`.
SENSOR_SIGMA = (PT100_SIGMA_C, round(superheat_sigma_K(), 2))
