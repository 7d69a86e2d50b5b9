"""Six-axis MEMS IMU (Bosch BMI088 class): white noise plus a random-walk bias on each axis.

Per sample, with ``dt`` the sample interval and ``w`` independent standard normal draws:

    y_k = u_k + b_k + (N / √dt) w_k          (N: noise density, white noise of bandwidth 1/(2 dt))
    b_{k+1} = b_k + K √dt w'_k                (K: bias random-walk density)

so the Allan deviation of a static record is ``N / √τ`` at short ``τ`` and ``K √(τ/3)`` at long
``τ`` (IEEE Std 952, rate/acceleration random walk).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import check_shape, param, validate
from trackerpose_ros.core.randomness import NormalStream

STANDARD_GRAVITY_MPS2 = 9.80665  # 3rd CGPM (1901): converts the datasheet's g to m/s².


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class ImuParams:
    """The IMU's rate and noise figures (node parameters of ``imu_publisher``)."""

    # CONTRACT.md: /imu/data at 500 Hz.
    rate_hz: float = param(500.0, 'IMU output data rate', 'Hz', low=1.0, high=10000.0)
    # Bosch BMI088 datasheet: gyroscope rate noise density 0.014 °/s/√Hz.
    gyro_noise_density_radps_per_sqrthz: float = param(
        math.radians(0.014), 'gyroscope white-noise density', 'rad/s/sqrt(Hz)', low=0.0, high=1.0)
    # Bosch BMI088 datasheet: accelerometer noise density 175 µg/√Hz.
    accel_noise_density_mps2_per_sqrthz: float = param(
        175e-6 * STANDARD_GRAVITY_MPS2, 'accelerometer white-noise density', 'm/s^2/sqrt(Hz)',
        low=0.0, high=10.0)
    # The datasheet gives no random-walk figure. Allan-variance values of a Bosch MEMS IMU of the
    # same class (RealSense D455, OpenVINS config rs_d455/kalibr_imu_chain.yaml "values from
    # allan plots"): 1.11e-6 rad/s²/√Hz and 4.13e-5 m/s³/√Hz.
    gyro_bias_random_walk_radps2_per_sqrthz: float = param(
        1.1e-6, 'gyroscope bias random-walk density', 'rad/s^2/sqrt(Hz)', low=0.0, high=1.0)
    accel_bias_random_walk_mps3_per_sqrthz: float = param(
        4.1e-5, 'accelerometer bias random-walk density', 'm/s^3/sqrt(Hz)', low=0.0, high=10.0)
    # Turn-on biases well inside the BMI088 datasheet's typical zero-rate offset (±1 °/s) and
    # zero-g offset (±20 mg): about 0.1-0.2 °/s and 4-9 mg.
    gyro_bias_initial_radps: tuple[float, ...] = param(
        (0.0035, -0.0020, 0.0028), 'gyroscope bias at start', 'rad/s', low=-0.2, high=0.2,
        length=3)
    accel_bias_initial_mps2: tuple[float, ...] = param(
        (0.06, -0.04, 0.09), 'accelerometer bias at start', 'm/s^2', low=-2.0, high=2.0,
        length=3)

    def __post_init__(self) -> None:
        validate(self)


def white_noise_sigma(density_per_sqrthz: float, dt_s: float) -> float:
    """Standard deviation of one sample of white noise of density ``N``: ``N / √dt``."""
    return density_per_sqrthz / math.sqrt(dt_s)


def white_noise_covariance(density_per_sqrthz: float, rate_hz: float) -> np.ndarray:
    """Per-axis white-noise covariance (3×3, isotropic) of samples at ``rate_hz``."""
    return np.eye(3) * white_noise_sigma(density_per_sqrthz, 1.0 / rate_hz) ** 2


class ImuModel:
    """One IMU: holds the current biases and draws noise from ``rng``.

    Per sample it runs on Python floats (the three axes are too few for numpy's per-call cost)
    with the noise from a :class:`~trackerpose_ros.core.randomness.NormalStream`: the values
    and arithmetic of ``rng.standard_normal((4, 3))`` and the array expressions, one for one.

    Parameters
    ----------
    params : ImuParams
        Noise figures and initial biases.
    rng : numpy.random.Generator
        The IMU's own stream (``block_rng(seed, 'imu')``).
    """

    def __init__(self, params: ImuParams, rng: np.random.Generator) -> None:
        self.params = params
        self._noise = NormalStream(rng, chunk=12 * 256)
        self._accel_bias = [float(b) for b in params.accel_bias_initial_mps2]
        self._gyro_bias = [float(b) for b in params.gyro_bias_initial_radps]

    @property
    def accel_bias_mps2(self) -> np.ndarray:
        """The current accelerometer bias [m/s²] (3,)."""
        return np.array(self._accel_bias)

    @property
    def gyro_bias_radps(self) -> np.ndarray:
        """The current gyroscope bias [rad/s] (3,)."""
        return np.array(self._gyro_bias)

    def measure(self, specific_force_mps2: np.ndarray, angular_rate_radps: np.ndarray,
                dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """One sample: the true values plus the current biases and white noise.

        Parameters
        ----------
        specific_force_mps2, angular_rate_radps : array of shape (3,)
            Exact specific force [m/s²] and angular rate [rad/s] in ``imu_link``.
        dt_s : float
            Interval since the previous sample [s]: sets the white-noise σ and the bias step.

        Returns
        -------
        accel_mps2, gyro_radps : ndarray of shape (3,)
        """
        force = check_shape('specific_force_mps2', specific_force_mps2, (3,)).tolist()
        rate = check_shape('angular_rate_radps', angular_rate_radps, (3,)).tolist()
        if not 0.0 < dt_s < math.inf:
            raise ValueError(f'dt_s [s] must be positive and finite, got {dt_s!r}')
        p = self.params
        draws = self._noise.take(12).tolist()
        accel_sigma = white_noise_sigma(p.accel_noise_density_mps2_per_sqrthz, dt_s)
        gyro_sigma = white_noise_sigma(p.gyro_noise_density_radps_per_sqrthz, dt_s)
        root_dt = math.sqrt(dt_s)
        accel_walk = p.accel_bias_random_walk_mps3_per_sqrthz * root_dt
        gyro_walk = p.gyro_bias_random_walk_radps2_per_sqrthz * root_dt
        accel_bias, gyro_bias = self._accel_bias, self._gyro_bias
        accel = [force[i] + accel_bias[i] + accel_sigma * draws[i] for i in range(3)]
        gyro = [rate[i] + gyro_bias[i] + gyro_sigma * draws[3 + i] for i in range(3)]
        self._accel_bias = [accel_bias[i] + accel_walk * draws[6 + i] for i in range(3)]
        self._gyro_bias = [gyro_bias[i] + gyro_walk * draws[9 + i] for i in range(3)]
        return np.array(accel), np.array(gyro)

    def accel_covariance(self) -> np.ndarray:
        """Accelerometer white-noise covariance at the nominal rate [(m/s²)²] (3×3)."""
        return white_noise_covariance(self.params.accel_noise_density_mps2_per_sqrthz,
                                      self.params.rate_hz)

    def gyro_covariance(self) -> np.ndarray:
        """Gyroscope white-noise covariance at the nominal rate [(rad/s)²] (3×3)."""
        return white_noise_covariance(self.params.gyro_noise_density_radps_per_sqrthz,
                                      self.params.rate_hz)
