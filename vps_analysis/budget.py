"""Total centroid error budget: the seed paper's eq. (3), its section 3.3 arithmetic, and
the budget done right (moves are differences of two positions, the significance of the
difference, jitter dithering the quantization error), carried to the pose.

Model and conventions
---------------------
* sigma_q(phase map): the quantization error e(dx, dy) of one estimator for a circle of
  radius R, on a periodic grid of sub-pixel phases (the section 3.1 method: pathre16
  rendering, threshold at half coverage).
* A move of s px changes the phase: its quantization error is e(phi + s) - e(phi), whose
  std over phases is *not* sigma_q (about 1.65 sigma_q for binary, R = 20, s = 0.64 px).
* Jitter dithers: averaging many frames whose whole image moved by delta ~ N(0, sigma_1^2)
  replaces e by its Gaussian smoothing (e * g_sigma1); the *bias* left after averaging is
  the std of the smoothed map. (Per-line jitter dithers more than this whole-frame model.)
* The jitter part of one position averaged over M frames is sigma_j(M) (measured); of a
  move, sqrt(2) sigma_j(M).

References
----------
Seed paper section 3.3, eq. (3), Table 1, Fig. 2 (section 3.1); DESIGN.md "Error budget".
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from vps_centroid.errors import ParameterError
from vps_centroid.extract import ESTIMATORS, estimate_windows
from vps_centroid.sim.render import disc_coverage_stack

__all__ = ["PAPER_SIGMA_J", "PAPER_SIGMA_Q_R20", "TARGET_TOLERANCE_M", "PaperBudget", "paper_budget",
           "PhaseMap", "quantization_phase_map", "move_quantization_std", "dithered_std",
           "MoveBudget", "move_budget", "Table1Stats", "table1_stats", "PoseBudget", "pose_budget",
           "eq3", "moves_from_positions", "plateaus", "dithering_table"]

PAPER_SIGMA_J = 0.01          # px, 50 images averaged (section 3.3)
PAPER_SIGMA_Q_R20 = 0.033835  # px, Fig. 2 at R = 20 (section 3.3)
TARGET_TOLERANCE_M = 0.006 * 0.0254  # +-0.006 in on circle centres (DESIGN.md)


def eq3(sigma_j: float, sigma_q: float) -> float:
    """Eq. (3): sigma_t = sqrt(sigma_j^2 + sigma_q^2) (px)."""
    return float(math.hypot(sigma_j, sigma_q))


@dataclass(frozen=True)
class Table1Stats:
    """Table 1 summarised: mean of the per-point stds and its standard error.

    Attributes
    ----------
    mean_std_px : float, average of the 9 stds (the paper's 0.0406407)
    se_px : float, standard error of that mean, std(ddof=1)/sqrt(n)
    n_points : int
    mean_move_px : float
    column_anova_p : float, one-way ANOVA of the average moves by target column (points
        1,4,7 / 2,5,8 / 3,6,9 "should have nearly the same average moves")
    """

    mean_std_px: float
    se_px: float
    n_points: int
    mean_move_px: float
    column_anova_p: float


def table1_stats(moves_px=None, std_px=None) -> Table1Stats:
    from .report.paper import TABLE1_MOVES_PX, TABLE1_STD_PX
    mv = np.asarray(TABLE1_MOVES_PX if moves_px is None else moves_px, float)
    sd = np.asarray(TABLE1_STD_PX if std_px is None else std_px, float)
    p = float("nan")
    if mv.size == 9:
        cols = [mv[[0, 3, 6]], mv[[1, 4, 7]], mv[[2, 5, 8]]]
        p = float(stats.f_oneway(*cols).pvalue)
    return Table1Stats(float(sd.mean()), float(sd.std(ddof=1) / np.sqrt(sd.size)), int(sd.size),
                       float(mv.mean()), p)


@dataclass(frozen=True)
class PaperBudget:
    """Section 3.3 as the paper computes it, and whether its difference is significant.

    Attributes
    ----------
    sigma_j_px, sigma_q_px : float, the paper's inputs
    predicted_px : float, eq. (3) (0.03528)
    measured_px : float, mean of Table 1's stds (0.0406407)
    difference_px : float (0.0053607)
    se_px : float, standard error of the 9-point mean
    t : float, difference / se
    p_value : float, two-sided, Student t with n-1 dof
    significant : bool, p < 0.05
    """

    sigma_j_px: float
    sigma_q_px: float
    predicted_px: float
    measured_px: float
    difference_px: float
    se_px: float
    t: float
    p_value: float
    significant: bool


def paper_budget(sigma_j: float = PAPER_SIGMA_J, sigma_q: float = PAPER_SIGMA_Q_R20,
                 table1: Table1Stats | None = None) -> PaperBudget:
    """Reproduce section 3.3: eq. (3) prediction against Table 1's average std."""
    t1 = table1 or table1_stats()
    pred = eq3(sigma_j, sigma_q)
    diff = t1.mean_std_px - pred
    t = diff / t1.se_px
    p = float(2 * stats.t.sf(abs(t), t1.n_points - 1))
    return PaperBudget(sigma_j, sigma_q, pred, t1.mean_std_px, diff, t1.se_px, float(t), p, bool(p < 0.05))


@dataclass(frozen=True)
class PhaseMap:
    """Quantization error over one pixel of sub-pixel phases (periodic).

    Attributes
    ----------
    radius_px : float
    estimator : str
    step_px : float, grid step (phases 0, step, ..., 1 - step in x and y)
    err_x, err_y : (P, P) float64, px, [iy, ix]
    """

    radius_px: float
    estimator: str
    step_px: float
    err_x: np.ndarray
    err_y: np.ndarray

    @property
    def sigma_q_x(self) -> float:
        return float(np.std(self.err_x))

    @property
    def sigma_q_y(self) -> float:
        return float(np.std(self.err_y))


def quantization_phase_map(radius_px: float, estimator: str = "binary", *, step_px: float = 0.02,
                           render: str = "pathre16") -> PhaseMap:
    """The section 3.1 error of ``estimator`` at every phase of a periodic grid.

    ``step_px`` must divide 1 (0.02 gives 50 x 50 phases; 0.64 px moves fall on the grid).
    """
    if estimator not in ESTIMATORS:
        raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    n = int(round(1.0 / step_px))
    if n < 4 or not math.isclose(n * step_px, 1.0, abs_tol=1e-9):
        raise ParameterError(f"step_px must divide 1 px into >= 4 steps, got {step_px!r}")
    ph = np.arange(n) * step_px
    dx, dy = np.meshgrid(ph, ph)
    size = 2 * int(math.ceil(radius_px)) + 6
    c0 = (size - 1) / 2.0 - 0.5
    centres = np.stack([c0 + dx.ravel(), c0 + dy.ravel()], axis=1)
    ex = np.empty(centres.shape[0])
    ey = np.empty(centres.shape[0])
    for s in range(0, centres.shape[0], 625):  # bounded memory
        c = centres[s:s + 625]
        win = disc_coverage_stack(c, radius_px, (size, size), mode=render) * 255.0
        xy, _ = estimate_windows(win, estimator=estimator, threshold=127.5, background=0.0, foreground=255.0)
        ex[s:s + 625] = xy[:, 0] - c[:, 0]
        ey[s:s + 625] = xy[:, 1] - c[:, 1]
    return PhaseMap(float(radius_px), estimator, float(step_px), ex.reshape(n, n), ey.reshape(n, n))


def move_quantization_std(pm: PhaseMap, step_px: float, axis: str = "x") -> float:
    """Std over phases of e(phi + step) - e(phi): the quantization part of one move (px).

    The step is applied along ``axis`` and rounded to the map's grid."""
    k = int(round(step_px / pm.step_px))
    e = pm.err_x if axis == "x" else pm.err_y
    d = np.roll(e, -k, axis=1 if axis == "x" else 0) - e
    return float(np.std(d))


def dithered_std(pm: PhaseMap, sigma_px: float, axis: str = "x") -> float:
    """Std over phases of the quantization error left after averaging many frames jittered
    by whole-frame shifts ~ N(0, sigma_px^2) along ``axis`` (periodic Gaussian smoothing)."""
    e = pm.err_x if axis == "x" else pm.err_y
    ax = 1 if axis == "x" else 0
    n = e.shape[ax]
    k = np.fft.fftfreq(n, d=pm.step_px)
    g = np.exp(-2 * (np.pi * k * sigma_px) ** 2)
    shape = [1, 1]
    shape[ax] = n
    sm = np.real(np.fft.ifft(np.fft.fft(e, axis=ax) * g.reshape(shape), axis=ax))
    return float(np.std(sm))


@dataclass(frozen=True)
class MoveBudget:
    """The budget of Table 1's quantity (std of moves), done right.

    Attributes
    ----------
    sigma_q_px : float, quantization std of one position
    sigma_q_move_px : float, of a move of ``step_px``
    ratio : float, sigma_q_move / sigma_q
    sigma_q_dithered_px : float, one position after averaging jittered frames
    sigma_q_move_dithered_px : float
    sigma_j_px : float, jitter of one M-frame mean
    sigma_j1_px : float, single-frame jitter used for the dithering
    predicted_move_px : float, sqrt(sigma_q_move^2 + 2 sigma_j^2), no dithering
    predicted_move_dithered_px : float, with dithering
    eq3_position_px : float, eq. (3) for one position (no dithering)
    eq3_dithered_px : float, eq. (3) with the dithered sigma_q
    overstatement : float, eq3_position / eq3_dithered (> 1: eq. 3 overstates)
    move_std_fixed_phase_p10_px, _p50_px, _p90_px : float, percentiles over the phase
        across the move (y for a horizontal move) of the move std: one feature keeps its
        y phase while the stage moves it in x, so features differ (Table 1's spread)
    """

    radius_px: float
    estimator: str
    step_px: float
    sigma_q_px: float
    sigma_q_move_px: float
    ratio: float
    sigma_q_dithered_px: float
    sigma_q_move_dithered_px: float
    sigma_j_px: float
    sigma_j1_px: float
    predicted_move_px: float
    predicted_move_dithered_px: float
    eq3_position_px: float
    eq3_dithered_px: float
    overstatement: float
    move_std_fixed_phase_p10_px: float = float("nan")
    move_std_fixed_phase_p50_px: float = float("nan")
    move_std_fixed_phase_p90_px: float = float("nan")

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def move_budget(pm: PhaseMap, *, step_px: float = 0.64, sigma_j_px: float = PAPER_SIGMA_J,
                sigma_j1_px: float = 0.0187, axis: str = "x") -> MoveBudget:
    """Budget of the std of moves of ``step_px`` (Table 1) from a phase map and the jitter.

    Parameters
    ----------
    pm : PhaseMap
    step_px : float, the move (0.5 mm = about 0.64 px in section 3.3)
    sigma_j_px : float, jitter std of one averaged position (M frames)
    sigma_j1_px : float, single-frame jitter std (dithering amplitude; camera sync 0.0187)
    """
    sq = float(np.std(pm.err_x if axis == "x" else pm.err_y))
    sqm = move_quantization_std(pm, step_px, axis)
    sd = dithered_std(pm, sigma_j1_px, axis)
    # dithered move: smooth the map first, then difference
    e = pm.err_x if axis == "x" else pm.err_y
    ax = 1 if axis == "x" else 0
    n = e.shape[ax]
    kf = np.fft.fftfreq(n, d=pm.step_px)
    g = np.exp(-2 * (np.pi * kf * sigma_j1_px) ** 2)
    shape = [1, 1]
    shape[ax] = n
    sm = np.real(np.fft.ifft(np.fft.fft(e, axis=ax) * g.reshape(shape), axis=ax))
    k = int(round(step_px / pm.step_px))
    sdm = float(np.std(np.roll(sm, -k, axis=ax) - sm))
    d_fixed = np.roll(e, -k, axis=ax) - e
    per = d_fixed.std(axis=ax)
    p10, p50, p90 = (float(v) for v in np.percentile(per, [10, 50, 90]))
    pred = math.sqrt(sqm ** 2 + 2 * sigma_j_px ** 2)
    pred_d = math.sqrt(sdm ** 2 + 2 * sigma_j_px ** 2)
    e3 = eq3(sigma_j_px, sq)
    e3d = eq3(sigma_j_px, sd)
    return MoveBudget(pm.radius_px, pm.estimator, float(step_px), sq, sqm, sqm / sq if sq > 0 else float("nan"),
                      sd, sdm, float(sigma_j_px), float(sigma_j1_px), pred, pred_d, e3, e3d,
                      e3 / e3d if e3d > 0 else float("nan"), p10, p50, p90)


def moves_from_positions(positions_px) -> dict:
    """Table 1 style statistics from averaged positions per step.

    Parameters
    ----------
    positions_px : (S, F) float, px, the averaged position of each feature at each stage
        step (S >= 3)

    Returns
    -------
    dict with per-feature ``mean_move_px`` (F,), ``std_move_px`` (F,), ``mean_std_px``,
    ``se_px`` (standard error of the mean of the per-feature stds), ``moves_px`` (S-1, F)
    """
    p = np.asarray(positions_px, float)
    if p.ndim != 2 or p.shape[0] < 3:
        raise ParameterError(f"positions must be (S >= 3, F), got shape {p.shape}")
    mv = np.diff(p, axis=0)
    sd = mv.std(axis=0, ddof=1)
    return {"moves_px": mv, "mean_move_px": mv.mean(axis=0), "std_move_px": sd,
            "mean_std_px": float(sd.mean()),
            "se_px": float(sd.std(ddof=1) / np.sqrt(sd.size)) if sd.size > 1 else float("nan")}


@dataclass(frozen=True)
class PoseBudget:
    """Pose error from centroid error and target tolerance (1 sigma).

    Attributes
    ----------
    sigma_px : float, centroid error per axis
    tolerance_m : float, half-width of the uniform circle-centre tolerance
    n_features : int
    position_std_m : (3,) float, camera-frame x, y, z (centroid and tolerance together)
    rotation_std_deg : (3,) float, small rotations about camera x, y, z
    position_std_centroid_only_m, rotation_std_centroid_only_deg : (3,) float
    position_std_tolerance_only_m, rotation_std_tolerance_only_deg : (3,) float
    """

    sigma_px: float
    tolerance_m: float
    n_features: int
    position_std_m: np.ndarray
    rotation_std_deg: np.ndarray
    position_std_centroid_only_m: np.ndarray
    rotation_std_centroid_only_deg: np.ndarray
    position_std_tolerance_only_m: np.ndarray
    rotation_std_tolerance_only_deg: np.ndarray

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}


def pose_budget(sigma_px: float, *, target=None, camera=None, pose=None,
                tolerance_m: float = TARGET_TOLERANCE_M, radius_px: float = 20.0,
                distance_m: float = 0.5) -> PoseBudget:
    """Linearised pose covariance from independent centroid errors (sigma_px per axis) and
    uniform circle-centre errors (+-tolerance_m in the target plane, std tol/sqrt 3).

    Sigma_pose = (J^T J)^-1 J^T Sigma_px J (J^T J)^-1 with J = d(px)/d(pose) of
    :func:`vps_centroid.pose.pose_jacobian`; the tolerance enters as pixel covariance
    A Sigma_X A^T, A = d(px)/d(X) per circle. Defaults: the package's 6 x 6 target,
    front-on at ``distance_m``, camera focal length giving circles of ``radius_px``.
    """
    from vps_centroid.geometry import Pose
    from vps_centroid.pose import pose_jacobian
    from vps_centroid.sim.scene import camera_for_radius
    from vps_centroid.target import load_target

    if not (sigma_px >= 0 and tolerance_m >= 0):
        raise ParameterError(f"sigma_px and tolerance_m must be >= 0, got {sigma_px!r}, {tolerance_m!r}")
    tgt = target or load_target(None)
    cam = camera or camera_for_radius(radius_px, tgt, distance_m=distance_m)
    ps = pose or Pose.facing(distance_m)
    pts = tgt.points()
    J = pose_jacobian(cam, ps, pts).reshape(-1, 6)             # (2N, 6)
    # d(px)/d(X) for in-plane target errors: dproj @ R[:, :2]
    xc = ps.apply(pts)
    n = len(pts)
    A = np.zeros((n, 2, 2))
    z = xc[:, 2]
    dproj = np.zeros((n, 2, 3))
    dproj[:, 0, 0] = cam.fx / z
    dproj[:, 0, 2] = -cam.fx * xc[:, 0] / z ** 2
    dproj[:, 1, 1] = cam.fy / z
    dproj[:, 1, 2] = -cam.fy * xc[:, 1] / z ** 2
    A = dproj @ ps.rotation[:, :2]
    s_t2 = tolerance_m ** 2 / 3.0
    cov_tol = np.zeros((2 * n, 2 * n))
    for i in range(n):
        cov_tol[2 * i:2 * i + 2, 2 * i:2 * i + 2] = s_t2 * A[i] @ A[i].T
    cov_c = sigma_px ** 2 * np.eye(2 * n)
    JtJ_inv = np.linalg.inv(J.T @ J)
    P = JtJ_inv @ J.T

    def out(cov):
        c = P @ cov @ P.T
        d = np.sqrt(np.clip(np.diag(c), 0, None))
        return d[:3], np.degrees(d[3:])

    pt, rt = out(cov_c + cov_tol)
    pc, rc = out(cov_c)
    po, ro = out(cov_tol)
    return PoseBudget(float(sigma_px), float(tolerance_m), n, pt, rt, pc, rc, po, ro)


def plateaus(series_px, *, min_jump_px: float | None = None, k_sigma: float = 8.0, trim: int = 2,
             min_frames: int = 5) -> list[tuple[int, int]]:
    """Held positions of a translation-stage recording: [start, stop) frame ranges between
    jumps of the (common-mode) series.

    A jump is a frame-to-frame change above ``max(k_sigma * robust std of the differences,
    min_jump_px)``; ``trim`` frames are dropped at each end of a plateau, and plateaus
    shorter than ``min_frames`` are ignored.
    """
    y = np.asarray(series_px, float)
    ok = np.isfinite(y)
    yi = np.interp(np.arange(y.size), np.flatnonzero(ok), y[ok]) if ok.any() else y
    d = np.diff(yi)
    if d.size == 0:
        return []
    s = 1.4826 * float(np.median(np.abs(d - np.median(d))))
    thr = max(k_sigma * s, min_jump_px or 0.0, 1e-12)
    cuts = np.flatnonzero(np.abs(d) > thr) + 1
    edges = np.concatenate([[0], cuts, [y.size]])
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        a2, b2 = a + trim, b - trim
        if b2 - a2 >= min_frames:
            out.append((int(a2), int(b2)))
    return out


def dithering_table(pm: PhaseMap, sigmas_px=(0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2), axis: str = "x"):
    """[(sigma_1 px, dithered sigma_q px, fraction of sigma_q left)] for a range of
    single-frame jitters: where averaging jittered frames shrinks the quantization bias."""
    sq = float(np.std(pm.err_x if axis == "x" else pm.err_y))
    return [(float(s), dithered_std(pm, s, axis), dithered_std(pm, s, axis) / sq) for s in sigmas_px]
