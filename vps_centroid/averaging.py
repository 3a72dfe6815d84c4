"""Block-averaged poses with a covariance from the block's own scatter, honest when the
frame-to-frame jitter is correlated in time.

The mean of M frames has variance ``sigma^2 c / M`` with
``c = 1 + 2 sum_{k>=1} (1 - k/M) rho_k``; for white jitter c = 1 and ``S / M`` is right,
but sync wobble, drift and vibration make rho_k > 0 for tens of frames (seed paper
section 3.2.2, Fig. 7: averaging 32 images reduces the std by only about 30 %), and then
``S / M`` is several times too small. Worse, the block's own sample variance S is itself
biased low by the same correlation, ``E[S] = sigma^2 (M - c) / (M - 1)``.

We estimate, per component of the 6-vector (position x, y, z; small rotations about the
camera's x, y, z axes, as the per-frame covariance of :mod:`vps_centroid.pose`), the
variance of the block mean directly from the demeaned autocovariances ``C_k`` (1/M
normalisation) of the block, pooled with up to ``history_blocks - 1`` previous blocks of
the same length when an :class:`BlockAverager` holds them. Demeaning biases every
``C_k`` by about ``-V`` (V the variance of the mean), which the estimator solves for:

    V = (C_0 + 2 sum_{k=1}^{L} C_k) / (M - c_L),   c_L = 1 + 2 sum_{k=1}^{L} (1 - k/M),

with the lag window L chosen by Geyer's initial positive sequence on the pooled
autocovariances (at most M / 3). The effective sample size reported is
``n_eff = sigma_hat^2 / V`` with ``sigma_hat^2 = C_0 + V``. The covariance of the mean is
``D R D`` with R the block's sample correlation matrix and ``D = diag(sqrt(V))``.

References
----------
Seed paper section 3.2.2 (groups of M images averaged), Fig. 7; C. J. Geyer, "Practical
Markov chain Monte Carlo", Statistical Science 7(4), 1992 (initial positive sequence);
F. L. Markley et al., "Averaging quaternions", J. Guidance 30(4), 2007.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from .errors import ParameterError
from .geometry import Pose, average_quaternions, matrix_from_quaternion

__all__ = ["AveragedPose", "average_poses", "BlockAverager", "block_mean_variance", "pose_deviations"]


@dataclass(frozen=True)
class AveragedPose:
    """The mean pose of a block of frames.

    Attributes
    ----------
    pose : Pose
        Mean position; mean rotation by quaternion averaging (Markley).
    covariance : (6, 6) float64
        Of the mean: (x, y, z m; rotations about the camera's x, y, z rad).
    naive_covariance : (6, 6) float64
        ``S / M``, for comparison (too small under correlated jitter).
    scatter_covariance : (6, 6) float64
        Per-frame sample covariance S of the block (ddof = 1).
    n_frames : int
    n_effective : (6,) float64
        Effective number of independent frames per component.
    stamp_s : float
        Mean acquisition time of the block (s), NaN when not given.
    reprojection_rms_px : float
        Mean of the frames' RMS.
    """

    pose: Pose
    covariance: np.ndarray
    naive_covariance: np.ndarray
    scatter_covariance: np.ndarray
    n_frames: int
    n_effective: np.ndarray
    stamp_s: float = float("nan")
    reprojection_rms_px: float = float("nan")
    #: (6, 6) part of ``covariance`` that averaging does not remove (quantization floor of
    #: eq. 3 and the target's tolerance), added by :class:`vps_centroid.pose.PoseTracker`
    floor_covariance: np.ndarray | None = None

    @property
    def position_m(self) -> np.ndarray:
        return self.pose.translation_m

    @property
    def quaternion(self) -> np.ndarray:
        return self.pose.quaternion

    def to_dict(self) -> dict:
        return {"t": self.stamp_s, "position": self.position_m.tolist(),
                "orientation": self.quaternion.tolist(), "reprojection_rms_px": self.reprojection_rms_px,
                "covariance": self.covariance.tolist(), "naive_covariance": self.naive_covariance.tolist(),
                "n_frames": self.n_frames, "n_effective": self.n_effective.tolist()}


def pose_deviations(positions_m: np.ndarray, quaternions: np.ndarray):
    """Mean pose and (M, 6) deviations (dt m, dtheta rad about the camera axes,
    ``R_i = exp([dtheta_i]x) R_mean``)."""
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(quaternions, dtype=np.float64).reshape(-1, 4)
    qm = average_quaternions(q)
    rm = matrix_from_quaternion(qm)
    tm = pos.mean(axis=0)
    dev = np.empty((len(pos), 6))
    dev[:, :3] = pos - tm
    dev[:, 3:] = _rotation_vectors(_matrices(q) @ rm.T)
    return Pose(rm, tm), dev


def _matrices(q: np.ndarray) -> np.ndarray:
    """(M, 3, 3) rotations of (M, 4) quaternions (qx, qy, qz, qw): ``matrix_from_quaternion``
    for all at once."""
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    out = np.empty((len(q), 3, 3))
    out[:, 0, 0] = 1 - 2 * (y * y + z * z)
    out[:, 0, 1] = 2 * (x * y - z * w)
    out[:, 0, 2] = 2 * (x * z + y * w)
    out[:, 1, 0] = 2 * (x * y + z * w)
    out[:, 1, 1] = 1 - 2 * (x * x + z * z)
    out[:, 1, 2] = 2 * (y * z - x * w)
    out[:, 2, 0] = 2 * (x * z - y * w)
    out[:, 2, 1] = 2 * (y * z + x * w)
    out[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def _rotation_vectors(r: np.ndarray) -> np.ndarray:
    """(M, 3) rotation vectors (log map) of (M, 3, 3) rotations, as ``cv2.Rodrigues`` gives
    them: from the skew part, ``theta / (2 sin theta) (r32 - r23, r13 - r31, r21 - r12)``;
    angles beyond 3 rad (where that loses precision) by ``cv2.Rodrigues`` itself."""
    v = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)
    s = 0.5 * np.linalg.norm(v, axis=1)                       # sin theta
    c = 0.5 * (np.trace(r, axis1=1, axis2=2) - 1.0)            # cos theta
    theta = np.arctan2(s, c)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(s > 1e-12, theta / (2.0 * s), 0.5 + theta * theta / 12.0)
    out = v * f[:, None]
    for i in np.nonzero(theta > 3.0)[0]:
        out[i] = cv2.Rodrigues(r[i])[0].reshape(3)
    return out


def _autocov(x: np.ndarray, max_lag: int) -> np.ndarray:
    """(max_lag + 1,) autocovariances of a demeaned series, 1/M normalisation."""
    m = len(x)
    return np.array([np.dot(x[: m - k], x[k:]) / m for k in range(max_lag + 1)])


def _geyer_lag(acs: np.ndarray) -> int:
    """Last lag of Geyer's initial positive sequence: pairs C_{2i} + C_{2i+1} > 0."""
    lag = 0
    n = len(acs) - 1
    for i in range(0, n, 2):
        pair = acs[i] + acs[i + 1]
        if pair <= 0:
            break
        lag = i + 1
    return min(lag, n)


def block_mean_variance(block, history=None) -> tuple[np.ndarray, np.ndarray]:
    """Variance of the mean of a block of M frames, per column.

    Parameters
    ----------
    block : (M, D) float64
        The block's deviations (any common reference), M >= 3.
    history : (L, D) float64, optional
        Frames immediately before the block, contiguous with it (same stationary scene).
        With L >= M the autocorrelation comes from the whole series (see the module
        docstring); otherwise from the block alone, by the self-consistent correction for
        its own demeaning (which underestimates when the correlation time approaches M).

    Returns
    -------
    var_mean : (D,) float64
    n_eff : (D,) float64
        M / c, the effective number of independent frames.
    """
    b = np.asarray(block, dtype=np.float64)
    m, dim = b.shape
    if m < 3:
        raise ParameterError(f"a block needs at least 3 frames, got {m}")
    h = None if history is None else np.asarray(history, dtype=np.float64).reshape(-1, dim)
    var = np.empty(dim)
    neff = np.empty(dim)
    s_block = b.var(axis=0, ddof=1)
    for j in range(dim):
        if h is not None and len(h) >= m:
            series = np.concatenate([h[:, j], b[:, j]])
            series = series - series.mean()
            acs = _autocov(series, m - 1)
            if not acs[0] > 0:
                var[j], neff[j] = 0.0, float(m)
                continue
            rho = acs / acs[0]
            lag = _geyer_lag(acs)
            ks = np.arange(1, lag + 1)
            c = 1.0 + 2.0 * np.sum((1.0 - ks / m) * rho[1: lag + 1])
            c = float(np.clip(c, 1.0, m - 1.0))
            sigma2 = s_block[j] * (m - 1) / (m - c)       # the block's own scatter, de-biased
            var[j] = sigma2 * c / m
            neff[j] = m / c
            continue
        x = b[:, j] - b[:, j].mean()
        max_lag = max(1, m // 3)
        acs = _autocov(x, max_lag)
        c0 = acs[0]
        if not c0 > 0:
            var[j], neff[j] = 0.0, float(m)
            continue
        lag = _geyer_lag(acs)
        ks = np.arange(1, lag + 1)
        num = c0 + 2.0 * acs[1: lag + 1].sum()
        c_l = 1.0 + 2.0 * np.sum(1.0 - ks / m)
        v = max(num / (m - c_l), c0 / (m - 1))              # never below the white value
        var[j] = v
        neff[j] = (c0 + v) / v
    return var, neff


def average_poses(positions_m, quaternions, *, stamps_s=None, rms_px=None, history_positions_m=None,
                  history_quaternions=None) -> AveragedPose:
    """Average a block of M per-frame poses.

    Parameters
    ----------
    positions_m : (M, 3) float64, m
    quaternions : (M, 4) float64, (qx, qy, qz, qw)
    stamps_s : (M,) float64, s, optional
    rms_px : (M,) float64, optional
        Per-frame reprojection RMS.
    history_positions_m, history_quaternions : (L, 3), (L, 4), optional
        The frames just before the block, contiguous with it (same stationary scene):
        the autocorrelation is estimated over history and block together.

    Returns
    -------
    AveragedPose

    References
    ----------
    Seed paper section 3.2.2; Markley et al. (2007).
    """
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 3)
    m = len(pos)
    if m < 3:
        raise ParameterError(f"a block needs at least 3 frames, got {m}")
    mean, dev = pose_deviations(pos, quaternions)
    scatter = np.cov(dev, rowvar=False, ddof=1)
    hist = None
    if history_positions_m is not None and len(history_positions_m):
        _, alldev = pose_deviations(np.concatenate([np.asarray(history_positions_m).reshape(-1, 3), pos]),
                                    np.concatenate([np.asarray(history_quaternions).reshape(-1, 4),
                                                    np.asarray(quaternions).reshape(-1, 4)]))
        hist, dev_common = alldev[:-m], alldev[-m:]
        var, neff = block_mean_variance(dev_common, hist)
    else:
        var, neff = block_mean_variance(dev)
    sd = np.sqrt(np.diag(scatter))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = scatter / np.outer(sd, sd)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    dsd = np.sqrt(var)
    cov = corr * np.outer(dsd, dsd)
    stamp = float(np.mean(stamps_s)) if stamps_s is not None and len(stamps_s) else float("nan")
    rms = float(np.mean(rms_px)) if rms_px is not None and len(rms_px) else float("nan")
    return AveragedPose(mean, cov, scatter / m, scatter, m, neff, stamp, rms)


class BlockAverager:
    """Collects per-frame poses and emits an :class:`AveragedPose` every ``block_size``
    frames; the autocorrelation is estimated over the current block and up to
    ``history_blocks - 1`` blocks before it (while the scene stays the same).

    Call :meth:`reset` when the target moves, so averages (and the autocorrelation)
    never straddle a move.
    """

    def __init__(self, block_size: int, *, history_blocks: int = 8):
        if isinstance(block_size, bool) or not isinstance(block_size, (int, np.integer)) or block_size < 3:
            raise ParameterError(f"block_size must be a whole number >= 3, got {block_size!r}")
        if isinstance(history_blocks, bool) or not isinstance(history_blocks, int) or history_blocks < 1:
            raise ParameterError(f"history_blocks must be a whole number >= 1, got {history_blocks!r}")
        self.block_size = int(block_size)
        self.history_blocks = history_blocks
        self._hist_pos = deque(maxlen=(history_blocks - 1) * self.block_size)
        self._hist_q = deque(maxlen=(history_blocks - 1) * self.block_size)
        self._clear()

    def _clear(self):
        self._pos, self._q, self._t, self._rms = [], [], [], []

    def __len__(self) -> int:
        """Frames in the current (incomplete) block."""
        return len(self._pos)

    def reset(self) -> None:
        """Start afresh: drop the current block and the history (the target moved)."""
        self._clear()
        self._hist_pos.clear()
        self._hist_q.clear()

    def add(self, position_m, quaternion, *, stamp_s: float = float("nan"),
            rms_px: float = float("nan")) -> AveragedPose | None:
        """Add a frame; returns the block's average when the block is full, else None."""
        p = np.asarray(position_m, dtype=np.float64).reshape(3)
        q = np.asarray(quaternion, dtype=np.float64).reshape(4)
        if not (np.isfinite(p).all() and np.isfinite(q).all()          # q.dot(q): np.linalg.norm's sum
                and math.isclose(math.sqrt(float(q.dot(q))), 1.0, abs_tol=1e-6)):
            raise ParameterError(f"pose must be finite with a unit quaternion, got {p.tolist()}, {q.tolist()}")
        self._pos.append(p)
        self._q.append(q)
        self._t.append(stamp_s)
        self._rms.append(rms_px)
        if len(self._pos) < self.block_size:
            return None
        hp = np.array(self._hist_pos) if self._hist_pos else None
        hq = np.array(self._hist_q) if self._hist_q else None
        out = average_poses(np.array(self._pos), np.array(self._q), stamps_s=np.array(self._t),
                            rms_px=np.array(self._rms), history_positions_m=hp, history_quaternions=hq)
        self._hist_pos.extend(self._pos)
        self._hist_q.extend(self._q)
        self._clear()
        return out
