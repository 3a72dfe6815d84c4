"""Repeatability statistics: per-feature mean and std, the paper's average std, block means.

References
----------
Seed paper section 3.2.2: "the average standard deviations for x, y, and area"; groups of
M consecutive centroids averaged "giving a reduced list of N/M centroid locations", M = 1..32
(Fig. 7).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vps_centroid.errors import ParameterError

__all__ = ["FeatureStats", "Repeatability", "BlockStd", "repeatability", "block_means", "block_std"]


def _as_2d(a, name: str) -> np.ndarray:
    v = np.asarray(a, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2:
        raise ParameterError(f"{name} must be (T,) or (T, F), got shape {v.shape}")
    return v


@dataclass(frozen=True)
class FeatureStats:
    """Mean and sample std (ddof=1) of one feature's x, y (px) and area (px^2)."""

    id: int
    n_frames: int
    mean_x: float
    mean_y: float
    mean_area: float
    std_x: float
    std_y: float
    std_area: float


@dataclass(frozen=True)
class Repeatability:
    """Per-feature statistics and their average over features (the paper's numbers).

    Attributes
    ----------
    features : tuple of FeatureStats
    std_x, std_y : float, px, mean over features of the per-feature std
    std_area : float, px^2
    """

    features: tuple
    std_x: float
    std_y: float
    std_area: float


def repeatability(x, y, area=None, ids=None) -> Repeatability:
    """Mean and std per feature, and the average standard deviations over features.

    Parameters
    ----------
    x, y : (T, F) float, px (NaN = feature not seen in that frame)
    area : (T, F) float, px^2, optional
    ids : (F,) int, optional (default 0..F-1)

    Returns
    -------
    Repeatability

    References
    ----------
    Seed paper section 3.2.2.
    """
    x, y = _as_2d(x, "x"), _as_2d(y, "y")
    if x.shape != y.shape:
        raise ParameterError(f"x and y must have one shape, got {x.shape} and {y.shape}")
    a = np.full_like(x, np.nan) if area is None else _as_2d(area, "area")
    if a.shape != x.shape:
        raise ParameterError(f"area must have shape {x.shape}, got {a.shape}")
    ids = np.arange(x.shape[1]) if ids is None else np.asarray(ids).ravel()
    if ids.size != x.shape[1]:
        raise ParameterError(f"ids must have {x.shape[1]} entries, got {ids.size}")
    feats = []
    for k in range(x.shape[1]):
        n = int(np.count_nonzero(np.isfinite(x[:, k]) & np.isfinite(y[:, k])))
        feats.append(FeatureStats(int(ids[k]), n, *(_mean(v[:, k]) for v in (x, y, a)),
                                  *(_std(v[:, k]) for v in (x, y, a))))
    return Repeatability(tuple(feats), *(_nanmean([getattr(f, n) for f in feats])
                                         for n in ("std_x", "std_y", "std_area")))


def _mean(v):
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def _std(v):
    v = v[np.isfinite(v)]
    return float(v.std(ddof=1)) if v.size > 1 else float("nan")


def _nanmean(vals):
    v = np.asarray(vals, float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def _mean_col_std(bm: np.ndarray) -> float:
    """Mean over columns of the sample std of each column's finite values (>= 3 needed)."""
    ok = np.isfinite(bm)
    cnt = ok.sum(axis=0)
    z = np.where(ok, bm, 0.0)
    mu = z.sum(axis=0) / np.maximum(cnt, 1)
    ss = (np.where(ok, bm - mu, 0.0) ** 2).sum(axis=0)
    use = cnt >= 3
    if not use.any():
        return float("nan")
    return float(np.mean(np.sqrt(ss[use] / (cnt[use] - 1))))


def block_means(series, block_size: int) -> np.ndarray:
    """Means of consecutive, non-overlapping groups of ``block_size`` frame slots.

    Parameters
    ----------
    series : (N,) or (N, F) float, NaN in dropped slots
    block_size : int >= 1, the paper's M in section 3.2.2

    Returns
    -------
    (N // M,) or (N // M, F) float64; a block with any missing slot is NaN (never
    averaged across a gap). A trailing partial block is dropped.
    """
    m = int(block_size)
    if m < 1 or m != block_size:
        raise ParameterError(f"block_size must be a whole number >= 1, got {block_size!r}")
    v = np.asarray(series, dtype=np.float64)
    nb = v.shape[0] // m
    if nb == 0:
        return v[:0]
    blocks = v[: nb * m].reshape((nb, m) + v.shape[1:])
    return blocks.mean(axis=1)  # NaN propagates: incomplete blocks are NaN


#: a std below this (px) is float rounding of identical positions (|x| ~ 1e3 px: eps |x| ~ 2e-13)
IDENTICAL_STD_PX = 1e-9


def _reduction(s: np.ndarray) -> float:
    """1 - s[-1] / s[0], NaN (without a warning) when s[0] is not finite or is only float
    rounding of identical positions (below IDENTICAL_STD_PX)."""
    return float(1 - s[-1] / s[0]) if np.isfinite(s[0]) and s[0] > IDENTICAL_STD_PX else float("nan")


@dataclass(frozen=True)
class BlockStd:
    """Std of block means vs block size (Fig. 7), averaged over features.

    Attributes
    ----------
    block_sizes : (K,) int, M
    std_x, std_y : (K,) float64, px; NaN where fewer than 3 complete blocks
    std_area : (K,) float64, px^2
    n_blocks : (K,) int, complete blocks (of the first feature)
    reduction_x, reduction_y : float, 1 - std(M_max)/std(1)
    """

    block_sizes: np.ndarray
    std_x: np.ndarray
    std_y: np.ndarray
    std_area: np.ndarray
    n_blocks: np.ndarray

    @property
    def reduction_x(self) -> float:
        """NaN when there is no scatter to reduce (std(1) zero or unknown)."""
        return _reduction(self.std_x)

    @property
    def reduction_y(self) -> float:
        return _reduction(self.std_y)

    def white_expectation(self, axis: str = "x") -> np.ndarray:
        """std(1)/sqrt(M): what white noise would give (px)."""
        s = getattr(self, f"std_{axis}")
        return s[0] / np.sqrt(self.block_sizes)


def block_std(x, y, area=None, block_sizes=range(1, 33)) -> BlockStd:
    """Std of the N/M block means for each M, per feature, averaged over features.

    Parameters
    ----------
    x, y : (N, F) float, px, on the regular frame grid (NaN = dropped)
    area : (N, F) float, px^2, optional
    block_sizes : iterable of int, default 1..32

    Returns
    -------
    BlockStd

    References
    ----------
    Seed paper section 3.2.2, Fig. 7a/7b.
    """
    x, y = _as_2d(x, "x"), _as_2d(y, "y")
    a = np.full_like(x, np.nan) if area is None else _as_2d(area, "area")
    ms = np.array(sorted(set(int(m) for m in block_sizes)))
    if ms.size == 0 or ms[0] < 1:
        raise ParameterError(f"block_sizes must be >= 1, got {list(block_sizes)!r}")
    out = {"x": [], "y": [], "a": []}
    nblk = []
    sums = {}
    for key, v in (("x", x), ("y", y), ("a", a)):
        # cumulative sums (NaN as 0, with a count): every block mean for every M from them
        ok = np.isfinite(v)
        mu = np.where(ok, v, 0.0).sum(axis=0) / np.maximum(ok.sum(axis=0), 1)  # centred: no precision loss
        z = np.vstack([np.zeros((1, v.shape[1])), np.cumsum(np.where(ok, v - mu, 0.0), axis=0)])
        c = np.vstack([np.zeros((1, v.shape[1]), np.int64), np.cumsum(ok, axis=0)])
        sums[key] = (z, c)
    for m in ms:
        for key in ("x", "y", "a"):
            z, c = sums[key]
            nb = (z.shape[0] - 1) // m
            bs = z[m:nb * m + 1:m] - z[0:(nb - 1) * m + 1:m]
            if c[-1].min() == z.shape[0] - 1:  # no missing slot: every block complete
                out[key].append(float(np.mean(np.std(bs, axis=0, ddof=1))) / m if nb >= 3 else float("nan"))
                if key == "x":
                    nblk.append(int(nb))
                continue
            full = (c[m:nb * m + 1:m] - c[0:(nb - 1) * m + 1:m]) == m
            bm = np.where(full, bs / m, np.nan)
            out[key].append(_mean_col_std(bm))
            if key == "x":
                nblk.append(int(np.count_nonzero(full[:, 0])))
    return BlockStd(ms, np.array(out["x"]), np.array(out["y"]), np.array(out["a"]),
                    np.array(nblk))
