"""Kinematic calibration of the robot from tracker points: model, identifiability, estimation.

Model
-----
The SMR centre in ``tracker`` at joint angles ``q`` is

    p(q; x) = T_base(x) · A_1(q_1; x) ⋯ A_6(q_6; x) · s(x)

with the standard-DH links ``A_i = Rz(q_i + θ_i) Tz(d_i) Tx(a_i) Rx(α_i)`` of ``kinematics.py``,
``T_base`` the pose of ``robot_base`` in ``tracker`` (position and URDF roll–pitch–yaw,
``R = Rz(yaw) Ry(pitch) Rx(roll)``) and ``s`` the SMR centre in ``tool0``. The parameter vector
``x`` holds the 33 values named by :data:`PARAMETER_NAMES`, in SI units (m, rad).

Identification Jacobian (exact at ``x``, in ``tracker``): with ``z_i``, ``x_i``, ``o_i`` the z
axis, x axis and origin of DH frame ``i`` and ``p`` the SMR centre,
``∂p/∂θ_i = z_{i-1} × (p − o_{i-1})``, ``∂p/∂d_i = z_{i-1}``, ``∂p/∂a_i = x_i``,
``∂p/∂α_i = x_i × (p − o_i)``; ``∂p/∂base_xyz = I``; a base angle turns ``p − o_base`` about
its axis (roll: ``R e_x``, pitch: ``Rz(yaw) e_y``, yaw: ``e_z``); ``∂p/∂s = R_tool0``.
``∂p/∂θ_i`` is also the joint Jacobian.

Identifiability
---------------
From positions alone, with a standard DH table and a free base and SMR offset, several of the
33 values have no effect of their own on a UR10 (:func:`select_parameters` finds them
numerically, :class:`Redundancy` says with what): ``θ_1`` and ``d_1`` move the SMR exactly as
the base's yaw and height do; the axes of joints 2, 3 and 4 are parallel, so ``d_2``, ``d_3``,
``d_4`` (shifts along parallel axes) act only through their sum; the four values of link 6 act
as a shift of the SMR in ``tool0`` (``a_6`` as ``smr_x``, ``α_6`` as ``smr_y``, ``d_6`` as
``smr_z``, ``θ_6`` as a turn of it about the flange axis). That leaves 25, Hollerbach &
Wampler's count for point measurements (``4R + 6 − 3 = 27``) less the two in-plane tilts of the
parallel axes that a standard DH table cannot express. With the SMR *on* the flange axis (the
default ``flange_to_smr_m``) joint 6 does not move it at all, and two more fold: ``a_5`` into
``θ_5`` and ``α_5`` into ``d_5`` (23 remain). Parameters are taken in a priority order (base
pose, SMR, then the links from the flange inwards) and one is kept only if its column of the
whitened, column-normalised Jacobian is farther than ``rank_tolerance`` from the span of those
kept, so the redundant ones fold into the base pose, ``d_4``, the SMR offset and link 5.

Estimation
----------
Each point residual ``e = z − p(q; x)`` is whitened, ``r = W e`` with ``Wᵀ W = Σ⁻¹`` and
``Σ = Σ_tracker + σ_q² J_q J_qᵀ`` (the tracker's point covariance plus the joint-reading noise
carried to the SMR), ``W`` fixed at the nominal model. Gaussian priors on the offsets from
nominal add rows ``δ / σ_prior``. Levenberg–Marquardt (``scipy.optimize.least_squares``,
``method='lm'``) starts at the nominal values. Covariance ``σ₀² (Jᵀ J)⁻¹`` with the a-posteriori
variance factor ``σ₀² = Σ r² / (m − n)`` (or 1, ``covariance_scale='a_priori'``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from trackerpose_ros.core.kinematics import RobotParams
from trackerpose_ros.core.params import check_shape, param, validate

_LINK_FIELDS = ('a', 'd', 'alpha', 'theta')
_BASE_FIELDS = ('base_x', 'base_y', 'base_z', 'base_roll', 'base_pitch', 'base_yaw')
_SMR_FIELDS = ('smr_x', 'smr_y', 'smr_z')
PARAMETER_NAMES: tuple[str, ...] = (
    tuple(f'{kind}{i}' for kind in _LINK_FIELDS for i in range(1, 7)) + _BASE_FIELDS
    + _SMR_FIELDS)
"""a1…a6, d1…d6 [m], alpha1…alpha6, theta1…theta6 [rad], base_x/y/z [m],
base_roll/pitch/yaw [rad], smr_x/y/z [m]."""
INDEX = {name: i for i, name in enumerate(PARAMETER_NAMES)}
_ANGLES = frozenset(n for n in PARAMETER_NAMES
                    if n.startswith(('alpha', 'theta')) or n in _BASE_FIELDS[3:])
# Base pose, SMR, then the links from the flange inwards (module docstring).
PRIORITY: tuple[str, ...] = _BASE_FIELDS + _SMR_FIELDS + tuple(
    f'{kind}{i}' for i in range(6, 0, -1) for kind in ('theta', 'd', 'a', 'alpha'))
# 20-bit joint encoders (EncoderParams default): one count 2π/2^20, uniform error RMS LSB/√12.
_ENCODER_NOISE_RAD = 2.0 * math.pi / 2 ** 20 / math.sqrt(12.0)


def parameter_unit(name: str) -> str:
    """``'rad'`` or ``'m'``."""
    return 'rad' if name in _ANGLES else 'm'


@dataclass(frozen=True)
class IdentificationParams:
    """What to estimate and how (``trackerpose calibrate robot identify``)."""

    estimate: tuple[str, ...] = param(
        (), 'parameters to estimate (empty: every identifiable one, chosen automatically)',
        element=str)
    fix: tuple[str, ...] = param((), 'parameters the automatic selection holds at nominal',
                                 element=str)
    prior_sigma_length_m: float = param(0.0, 'prior σ of every length offset (0: no prior)',
                                        'm', low=0.0, high=1.0)
    prior_sigma_angle_rad: float = param(0.0, 'prior σ of every angle offset (0: no prior)',
                                         'rad', low=0.0, high=1.0)
    joint_noise_rad: float = param(_ENCODER_NOISE_RAD, 'joint-reading noise σ (20-bit encoder '
                                   'quantisation)', 'rad', low=0.0, high=0.01)
    rank_tolerance: float = param(1e-6, 'distance of a unit Jacobian column from the span of '
                                  'the kept ones below which it is redundant', '',
                                  low=1e-14, high=0.1)
    covariance_scale: str = param('a_posteriori', 'scale the covariance by the a-posteriori '
                                  'variance factor or not', choices=('a_posteriori', 'a_priori'))
    correlation_threshold: float = param(0.5, 'report parameter correlations above this', '',
                                         low=0.0, high=1.0)
    max_evaluations: int = param(200, 'Levenberg–Marquardt function evaluations at most',
                                 low=1, high=100000)

    def __post_init__(self) -> None:
        validate(self)
        for field_name in ('estimate', 'fix'):
            names = getattr(self, field_name)
            unknown = [n for n in names if n not in INDEX]
            if unknown:
                raise ValueError(f'{field_name}: unknown parameter(s) {", ".join(unknown)}; '
                                 f'known: {", ".join(PARAMETER_NAMES)}')
            if len(set(names)) != len(names):
                raise ValueError(f'{field_name}: a parameter is named twice: {list(names)}')


class Observations(NamedTuple):
    """Tracker points of the SMR with the joint angles read at each pose."""

    joint_positions_rad: np.ndarray
    """(n, 6) joint readings."""
    points_m: np.ndarray
    """(n, 3) SMR centre measured in ``tracker``."""
    covariances_m2: np.ndarray
    """(n, 3, 3) covariance of each measured point."""


class Redundancy(NamedTuple):
    """A parameter left out because the kept ones already move the SMR as it does."""

    name: str
    combination: tuple[tuple[str, float], ...]
    """``(kept name, c)``: a change δ of ``name`` acts as ``c·δ`` of each kept name (first
    order); empty when the parameter has no effect on the SMR position at all."""

    def describe(self) -> str:
        if not self.combination:
            return f'{self.name}: no effect on the SMR position'
        terms = ' '.join(f'{c:+.3g}·{n}' for n, c in self.combination)
        return f'{self.name} ≡ {terms}'


class IdentifiabilityReport(NamedTuple):
    estimated: tuple[str, ...]
    redundant: tuple[Redundancy, ...]
    """Parameters the automatic selection left out (or, for an explicit ``estimate``, those
    held only by their prior), and what they are redundant with."""
    rank_all: int
    """Numerical rank of the Jacobian of all 33 parameters."""
    rank: int
    """Numerical rank of the Jacobian of the estimated parameters."""
    condition_number: float
    """Of the whitened Jacobian of the estimated parameters, columns scaled to unit norm."""
    singular_values: np.ndarray
    correlations: tuple[tuple[str, str, float], ...]
    """Pairs of estimated parameters correlated above ``correlation_threshold``."""


class IdentificationResult(NamedTuple):
    names: tuple[str, ...]
    """Estimated parameters."""
    offsets: np.ndarray
    """Estimate − nominal, per estimated parameter [m or rad]."""
    std: np.ndarray
    """Standard uncertainty of each estimate."""
    covariance: np.ndarray
    vector: np.ndarray
    """All 33 calibrated values (left-out ones at nominal)."""
    residuals_m: np.ndarray
    """(n, 3) measured − calibrated model."""
    sigma0: float
    """A-posteriori standard deviation of unit weight."""
    success: bool
    evaluations: int
    message: str
    report: IdentifiabilityReport


class ErrorStatistics(NamedTuple):
    mean_m: float
    rms_m: float
    max_m: float


def nominal_vector(robot: RobotParams) -> np.ndarray:
    """The 33 believed values of ``robot`` (nominal DH table, base pose, SMR offset)."""
    return np.concatenate([robot.dh_a_m, robot.dh_d_m, robot.dh_alpha_rad,
                           robot.dh_theta_offset_rad, robot.base_position_m, robot.base_rpy_rad,
                           robot.flange_to_smr_m]).astype(float)


def true_vector(robot: RobotParams) -> np.ndarray:
    """The emulated robot's true values: nominal DH table plus the injected errors."""
    errors = np.concatenate([robot.error_a_m, robot.error_d_m, robot.error_alpha_rad,
                             robot.error_theta_rad, np.zeros(9)])
    return nominal_vector(robot) + errors


def robot_from_vector(robot: RobotParams, belief: np.ndarray,
                      truth: np.ndarray | None = None) -> RobotParams:
    """``robot`` believing the values ``belief``, its true DH table ``truth`` (default: kept).

    The nominal fields take ``belief``; ``error_*`` become ``truth − belief`` so that the true
    DH table (``dh + error``) is ``truth[:24]``. ``RobotParams`` has one base pose and one SMR
    offset for belief and truth alike: those take ``belief``.
    """
    x = check_shape('belief', belief, (33,))
    t = true_vector(robot) if truth is None else check_shape('truth', truth, (33,))
    error = (t[:24] - x[:24]).tolist()
    x = x.tolist()
    return dataclasses.replace(
        robot, dh_a_m=tuple(x[0:6]), dh_d_m=tuple(x[6:12]), dh_alpha_rad=tuple(x[12:18]),
        dh_theta_offset_rad=tuple(x[18:24]), error_a_m=tuple(error[0:6]),
        error_d_m=tuple(error[6:12]), error_alpha_rad=tuple(error[12:18]),
        error_theta_rad=tuple(error[18:24]), base_position_m=tuple(x[24:27]),
        base_rpy_rad=tuple(x[27:30]), flange_to_smr_m=tuple(x[30:33]))


def chain_frames(vector: np.ndarray, q_rad: np.ndarray) -> np.ndarray:
    """Poses of ``robot_base`` and DH frames 1…6 in ``tracker``, shape ``(n, 7, 4, 4)``."""
    x = check_shape('vector', vector, (33,))
    q = check_shape('q_rad', q_rad, (-1, 6))
    theta = q + x[18:24]
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(x[12:18]), np.sin(x[12:18])
    a, d = x[0:6], x[6:12]
    links = np.zeros((len(q), 6, 4, 4))
    links[..., 0, 0], links[..., 0, 1], links[..., 0, 2], links[..., 0, 3] = (
        ct, -st * ca, st * sa, a * ct)
    links[..., 1, 0], links[..., 1, 1], links[..., 1, 2], links[..., 1, 3] = (
        st, ct * ca, -ct * sa, a * st)
    links[..., 2, 1], links[..., 2, 2], links[..., 2, 3] = sa, ca, d
    links[..., 3, 3] = 1.0
    frames = np.empty((len(q), 7, 4, 4))
    frames[:, 0] = np.eye(4)
    frames[:, 0, :3, :3] = Rotation.from_euler('xyz', x[27:30]).as_matrix()
    frames[:, 0, :3, 3] = x[24:27]
    for i in range(6):
        frames[:, i + 1] = frames[:, i] @ links[:, i]
    return frames


def smr_points(vector: np.ndarray, q_rad: np.ndarray) -> np.ndarray:
    """SMR centre in ``tracker`` [m] at each row of joint angles, shape ``(n, 3)``."""
    flange = chain_frames(vector, q_rad)[:, 6]
    return flange[:, :3, 3] + flange[:, :3, :3] @ np.asarray(vector, float)[30:33]


def parameter_jacobian(vector: np.ndarray, q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SMR centres ``(n, 3)`` and their derivatives by the 33 parameters ``(n, 3, 33)``."""
    x = np.asarray(vector, dtype=float)
    frames = chain_frames(x, q_rad)
    flange = frames[:, 6]
    p = flange[:, :3, 3] + flange[:, :3, :3] @ x[30:33]
    z_prev, o_prev = frames[:, :6, :3, 2], frames[:, :6, :3, 3]
    x_axis, o_this = frames[:, 1:, :3, 0], frames[:, 1:, :3, 3]
    jac = np.empty((len(p), 3, 33))
    jac[:, :, 0:6] = x_axis.transpose(0, 2, 1)
    jac[:, :, 6:12] = z_prev.transpose(0, 2, 1)
    jac[:, :, 12:18] = np.cross(x_axis, p[:, None, :] - o_this).transpose(0, 2, 1)
    jac[:, :, 18:24] = np.cross(z_prev, p[:, None, :] - o_prev).transpose(0, 2, 1)
    jac[:, :, 24:27] = np.eye(3)
    base = frames[0, 0, :3, :3]
    yaw = x[29]
    axes = np.array([base[:, 0], [-math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    arm = p - x[24:27]
    jac[:, :, 27:30] = np.cross(axes[None, :, :], arm[:, None, :]).transpose(0, 2, 1)
    jac[:, :, 30:33] = flange[:, :3, :3]
    return p, jac


def whitening(covariances_m2: np.ndarray, joint_jacobians: np.ndarray,
              joint_noise_rad: float) -> np.ndarray:
    """``W`` (n, 3, 3) with ``Wᵀ W = Σ⁻¹``, ``Σ = Σ_tracker + σ_q² J_q J_qᵀ``."""
    cov = check_shape('covariances_m2', covariances_m2, (-1, 3, 3))
    jq = check_shape('joint_jacobians', joint_jacobians, (len(cov), 3, 6))
    total = cov + joint_noise_rad ** 2 * jq @ jq.transpose(0, 2, 1)
    return np.linalg.inv(np.linalg.cholesky(total))


def select_parameters(jacobian: np.ndarray, order: tuple[str, ...],
                      tolerance: float) -> tuple[tuple[str, ...], tuple[Redundancy, ...]]:
    """Keep, in ``order``, each parameter whose Jacobian column adds to the kept span.

    Parameters
    ----------
    jacobian : array of shape (m, 33)
        Whitened residual Jacobian, columns in the order of :data:`PARAMETER_NAMES`.
    order : tuple of str
        Candidates, most wanted first.
    tolerance : float
        A unit column closer than this to the span of the kept columns is redundant; a column
        shorter than ``tolerance`` times the longest has no effect.

    Returns
    -------
    kept, redundant
    """
    jac = check_shape('jacobian', jacobian, (-1, 33))
    norms = np.linalg.norm(jac, axis=0)
    longest = norms.max()
    kept: list[str] = []
    redundant: list[Redundancy] = []
    basis = np.zeros((len(jac), 0))
    for name in order:
        column = jac[:, INDEX[name]]
        if norms[INDEX[name]] <= tolerance * longest:
            redundant.append(Redundancy(name, ()))
            continue
        unit = column / norms[INDEX[name]]
        rest = unit - basis @ (basis.T @ unit)
        rest -= basis @ (basis.T @ rest)  # second Gram–Schmidt pass
        distance = np.linalg.norm(rest)
        if distance > tolerance:
            kept.append(name)
            basis = np.column_stack([basis, rest / distance])
            continue
        kept_jac = jac[:, [INDEX[n] for n in kept]]
        coefficients = np.linalg.lstsq(kept_jac, column, rcond=None)[0]
        significant = np.abs(coefficients) * norms[[INDEX[n] for n in kept]] > \
            1e-3 * norms[INDEX[name]]
        redundant.append(Redundancy(name, tuple(
            (n, float(c)) for n, c, s in zip(kept, coefficients, significant, strict=True)
            if s)))
    return tuple(kept), tuple(redundant)


def _numerical_rank(jac: np.ndarray, tolerance: float) -> tuple[int, float, np.ndarray]:
    """Rank, condition number and singular values of ``jac`` with unit columns."""
    norms = np.linalg.norm(jac, axis=0)
    effective = norms > tolerance * norms.max()  # rounding noise is no column
    scaled = np.where(effective, jac / np.where(effective, norms, 1.0), 0.0)
    singular = np.linalg.svd(scaled, compute_uv=False)
    rank = int(np.sum(singular > tolerance * singular[0]))
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0.0 else math.inf
    return rank, condition, singular


def _prior_sigmas(names: tuple[str, ...], params: IdentificationParams) -> np.ndarray:
    """Prior σ per estimated parameter (0: none)."""
    return np.array([params.prior_sigma_angle_rad if n in _ANGLES
                     else params.prior_sigma_length_m for n in names])


def identify(robot: RobotParams, observations: Observations,
             params: IdentificationParams = IdentificationParams()) -> IdentificationResult:
    """Estimate the robot's kinematic parameters from tracker points (module docstring).

    Parameters
    ----------
    robot : RobotParams
        Its nominal fields are the starting point and the prior means.
    observations : Observations
        Joint readings, measured points and their covariances.
    params : IdentificationParams
        Which parameters, priors, noise of the joint readings.

    Raises
    ------
    ValueError
        If ``params.estimate`` names parameters that are redundant together and no prior
        covers them, or there are no more residuals (points and priors) than estimated
        parameters.
    """
    q = check_shape('joint_positions_rad', observations.joint_positions_rad, (-1, 6))
    z = check_shape('points_m', observations.points_m, (len(q), 3))
    x0 = nominal_vector(robot)
    _, jac0 = parameter_jacobian(x0, q)
    weights = whitening(observations.covariances_m2, jac0[:, :, 18:24], params.joint_noise_rad)
    data_jac0 = (weights @ jac0).reshape(-1, 33)
    rank_all, _, _ = _numerical_rank(data_jac0, params.rank_tolerance)
    if params.estimate:
        names = params.estimate
        _, redundant = select_parameters(data_jac0, names, params.rank_tolerance)
        uncovered = [r.describe() for r in redundant
                     if _prior_sigmas((r.name,), params)[0] == 0.0]
        if uncovered:
            raise ValueError('not identifiable from these points together with the other '
                             'estimated parameters (fix them or give a prior): '
                             + '; '.join(uncovered))
    else:
        order = tuple(n for n in PRIORITY if n not in params.fix)
        names, redundant = select_parameters(data_jac0, order, params.rank_tolerance)
    columns = np.array([INDEX[n] for n in names])
    prior = _prior_sigmas(names, params)
    with_prior = prior > 0.0
    redundancy = 3 * len(q) + int(with_prior.sum()) - len(names)
    if redundancy <= 0:
        # With no more residuals than unknowns the fit is exact whatever the errors: the
        # residuals are zero, so neither σ0 nor a check of the model comes out of it.
        needed = (len(names) - int(with_prior.sum())) // 3 + 1
        raise ValueError(f'{len(q)} points give {3 * len(q)} residuals '
                         f'(+{int(with_prior.sum())} priors) for {len(names)} estimated '
                         f'parameters: no redundancy to estimate their uncertainty or check the '
                         f'fit; use at least {needed} points')

    def full(delta: np.ndarray) -> np.ndarray:
        x = x0.copy()
        x[columns] += delta
        return x

    def residuals(delta: np.ndarray) -> np.ndarray:
        r = (weights @ (z - smr_points(full(delta), q))[:, :, None]).ravel()
        return np.concatenate([r, delta[with_prior] / prior[with_prior]])

    def jacobian(delta: np.ndarray) -> np.ndarray:
        _, jac = parameter_jacobian(full(delta), q)
        data = -(weights @ jac[:, :, columns]).reshape(-1, len(names))
        return np.vstack([data, np.diag(1.0 / np.where(with_prior, prior, 1.0))[with_prior]])

    solution = least_squares(residuals, np.zeros(len(names)), jac=jacobian, method='lm',
                             x_scale='jac', xtol=1e-12, ftol=1e-12, gtol=1e-12,
                             max_nfev=params.max_evaluations)
    delta = solution.x
    jac = jacobian(delta)
    dof = max(len(jac) - len(names), 1)
    sigma0 = math.sqrt(float(solution.fun @ solution.fun) / dof)
    scale = sigma0 ** 2 if params.covariance_scale == 'a_posteriori' else 1.0
    covariance = scale * np.linalg.pinv(jac.T @ jac)
    std = np.sqrt(np.diag(covariance))
    vector = full(delta)
    rank, condition, singular = _numerical_rank(jac[:3 * len(q)], params.rank_tolerance)
    correlations = _correlations(names, covariance, std, params.correlation_threshold)
    report = IdentifiabilityReport(names, redundant, rank_all, rank, condition, singular,
                                   correlations)
    return IdentificationResult(
        names=tuple(names), offsets=delta, std=std, covariance=covariance, vector=vector,
        residuals_m=z - smr_points(vector, q), sigma0=sigma0, success=bool(solution.success),
        evaluations=int(solution.nfev), message=str(solution.message), report=report)


def _correlations(names: tuple[str, ...], covariance: np.ndarray, std: np.ndarray,
                  threshold: float) -> tuple[tuple[str, str, float], ...]:
    """Pairs with ``|ρ| > threshold``, strongest first."""
    rho = covariance / np.outer(std, std)
    pairs = [(names[i], names[j], float(rho[i, j])) for i in range(len(names))
             for j in range(i + 1, len(names)) if abs(rho[i, j]) > threshold]
    return tuple(sorted(pairs, key=lambda pair: -abs(pair[2])))


def equivalent_truth(robot: RobotParams, names: tuple[str, ...],
                     q_rad: np.ndarray) -> np.ndarray:
    """The 33 values a noise-free calibration of ``names`` would recover (the rest nominal).

    The model with only ``names`` free is fitted to the emulated robot's true SMR points at
    ``q_rad``: redundant injected errors fold into the estimated parameters (``d_1`` into
    ``base_z``, link 6 into the SMR offset, …). This is what the estimates are compared with.
    """
    q = check_shape('q_rad', q_rad, (-1, 6))
    exact = Observations(q, smr_points(true_vector(robot), q), np.tile(np.eye(3), (len(q), 1, 1)))
    return identify(robot, exact, IdentificationParams(estimate=tuple(names),
                                                       joint_noise_rad=0.0)).vector


def position_errors_m(vector: np.ndarray, q_rad: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Distance [m] between each point and the model's SMR centre at the same joint angles."""
    q = check_shape('q_rad', q_rad, (-1, 6))
    points = check_shape('points_m', points_m, (len(q), 3))
    return np.linalg.norm(points - smr_points(vector, q), axis=1)


def error_statistics(errors_m: np.ndarray) -> ErrorStatistics:
    """Mean, RMS and maximum of position errors [m]."""
    e = np.asarray(errors_m, dtype=float)
    return ErrorStatistics(float(e.mean()), float(np.sqrt(np.mean(e * e))), float(e.max()))
