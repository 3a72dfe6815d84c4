"""A second, deliberately different generator of test recordings for the gap diagnosis.

Independent of ``vps_centroid.sim`` (the one allowed second implementation): its own
disc rendering (analytic coverage along x, 8 sub-rows per pixel in y), its own camera
projection, and effect *variants* that are not the catalogue's models, so the diagnosis is
tested on what it was not built around:

- ``line_jitter``: per-line shifts correlated between lines by a Gaussian kernel (not AR(1));
- ``sync_wobble``: a sine with a second harmonic (30 % of the fundamental);
- ``slow_drift``: a triangular wave (not a sine);
- ``dropout``: a y step with 0.2 s linear ramps at both ends;
- ``vibration``: band-limited noise (4th-order Butterworth band-pass), both axes;
- ``lens_distortion``: a polynomial radial lens (k1 r^2 + k2 r^4) moving each disc;
- ``lowpass``: a 2nd-order Butterworth along each line (not the catalogue's first-order RC),
  causal, at the RS-170 pixel rate (640 px per 52.6556 us);
- ``coherent_noise``: a trapezoidal pulse train (finite rise time, any frequency and duty,
  not the catalogue's ideal square wave) added to the line at each pixel's time (RS-170
  2:1 interlace), and the sync edge sampled at one instant (not averaged over its rise):
  a line whose sync the pulse hits is shifted by ``-v / slew`` in time;
- gray noise: Gaussian with std falling linearly with intensity.

and motions no catalogue effect has (for the residual mode decomposition), each a sinusoid
of ``period_s`` with a random phase:

- ``rotation_wobble``: the image turns by ``amplitude_rad`` about ``center_px`` (x, y);
- ``scale_breathing``: the image scales by ``1 + amplitude`` about ``center_px``;
- ``row_shear``: each row moves in x by ``amplitude_px_per_row * (y - height / 2)`` (a
  row-dependent shift, as a rolling shutter makes of a horizontal motion).

and a thermal scale drift (the catalogue's ``scale_drift``, in this generator's own
projection): ``scale_drift`` with ``amplitude_ppm`` and ``time_constant_s`` moves each disc
radially about the principal point by ``(x - cx) * a (1 - exp(-t / tau))`` (the disc's size
kept: a ppm change of the radius is invisible); no random draws.

and the effects of today's cameras, each in this generator's own image model:

- ``rolling_shutter`` (``line_time_s``): row ``j`` of frame ``n`` is exposed at
  ``n / fps + j * line_time_s``; every whole-frame motion above is evaluated at each row's own
  time (the periodic ones analytically; ``vibration`` is then drawn on a grid 16 times finer
  than the frames and interpolated), and each disc's rows are covered where that row's shift
  puts them (x and y);
- ``illumination_flicker``: a lamp whose light is ``1 + modulation cos(2 pi light_hz t + phi)``
  (``light_hz`` 100 Hz: twice 50 Hz mains), integrated over each frame's exposure
  (``exposure_s``, 64 points), multiplies plate and discs alike; the truth written is the
  frame gain's depth and its beat against the frame rate (``depth``, ``beat_hz``);
- ``compression``: each 8-bit frame through ``cv2.imencode('.jpg', quality)`` / ``imdecode``
  (what a compressed image transport delivers);
- ``defocus``: a geometric defocus, a pillbox (uniform disc) PSF whose radius breathes,
  ``radius_px + amplitude_px sin(2 pi t / period_s + phi)`` (not the catalogue's Gaussian). The
  truth gives the catalogue-equivalent ``sigma_px`` and ``amplitude_px`` in the catalogue's
  convention, R / sqrt(3) (the Gaussian that moves a disc's half-level contour as much, to
  first order), and also ``by_std`` (a pillbox of radius R has the std R / 2 along each axis)
  and ``area_equivalent`` (found numerically: the Gaussian std that shrinks the disc's
  half-level area as much, on a 0.1 px grid; within 4 % of R / sqrt(3)).

Ground truth (what was put in) is returned to the test and written to a JSON sidecar,
never into the recording's topics the tool reads.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy import signal

from vps_analysis.bag import BagWriter, camera_info_msg, image_msg
from vps_centroid.camera import CameraModel
from vps_centroid.target import load_target


@dataclass
class Spec:
    """One test recording: effects {name: params} at magnitudes the tool is not told."""

    effects: dict = field(default_factory=dict)
    frames: int = 300
    fps: float = 15.0
    radius_px: float = 15.0
    width: int = 640
    height: int = 480
    plate: float = 40.0
    circle: float = 210.0
    noise_sigma: float = 0.7          # gray levels at the plate, falling with intensity
    noise_slope: float = -0.001
    seed: int = 0
    offset_px: tuple = (0.23, -0.31)


def _disc_coverage(cx, cy, r, x0, y0, h, w, dx_rows, sub=8, dy_rows=None):
    """(h, w) coverage of a disc in a window at (x0, y0), each row shifted by dx_rows (h,)
    (and, with a rolling shutter, by dy_rows (h,) in y: each row sees the disc where it was
    at that row's time)."""
    ys = y0 + np.arange(h)[:, None] + (np.arange(sub)[None, :] + 0.5) / sub - 0.5     # (h, sub)
    cyr = cy if dy_rows is None else cy + dy_rows[:, None]
    half = np.sqrt(np.clip(r * r - (ys - cyr) ** 2, 0.0, None))                      # (h, sub)
    c = cx + dx_rows[:, None]
    lo, hi = c - half, c + half                                                      # (h, sub)
    xl = x0 + np.arange(w) - 0.5
    ov = np.clip(np.minimum(hi[:, :, None], xl[None, None, :] + 1) - np.maximum(lo[:, :, None], xl[None, None, :]),
                 0.0, 1.0)
    return ov.mean(1)


#: rolling shutter: the random vibration is drawn on a grid this many times finer than the frames
SHUTTER_OVERSAMPLE = 16


def _effect_series(spec: Spec, rng):
    """(F, 2) whole-frame shift of every frame, or (F, H, 2) of every row with a rolling shutter."""
    t = np.arange(spec.frames) / spec.fps
    rs = spec.effects.get("rolling_shutter")
    if rs:
        t = t[:, None] + np.arange(spec.height)[None, :] * float(rs["line_time_s"])       # (F, H)
    sh = np.zeros(t.shape + (2,))
    e = spec.effects
    if "sync_wobble" in e:
        p = e["sync_wobble"]
        w = 2 * math.pi * t / p["period_s"] + rng.uniform(0, 2 * math.pi)
        for k, a in ((0, p.get("amplitude_x_px", 0.0)), (1, p.get("amplitude_y_px", 0.0))):
            sh[..., k] += a * (np.sin(w) + 0.3 * np.sin(2 * w + 0.7))
    if "slow_drift" in e:
        p = e["slow_drift"]
        ph = (t / p["period_s"] + rng.uniform()) % 1.0
        sh[..., 0] += p["amplitude_px"] * (4 * np.abs(ph - 0.5) - 1.0)
    if "dropout" in e:
        p = e["dropout"]
        s0, d = p["start_s"], p["duration_s"]
        ramp = 0.2
        up = np.clip((t - s0) / ramp, 0, 1) * np.clip((s0 + d - t) / ramp, 0, 1)
        sh[..., 1] += p["offset_y_px"] * up
    if "vibration" in e:
        p = e["vibration"]
        lo, hi = p.get("band_hz", (0.3, 2.0))
        b, a = signal.butter(4, [lo / (spec.fps / 2), hi / (spec.fps / 2)], btype="band")
        if rs:
            # the same band-limited noise on a finer grid, interpolated at every row's time
            os_ = SHUTTER_OVERSAMPLE
            fs = spec.fps * os_
            b, a = signal.butter(4, [lo / (fs / 2), hi / (fs / 2)], btype="band")
            tf = np.arange(spec.frames * os_ + os_) / fs
        for k, s in ((0, p.get("sigma_x_px", 0.0)), (1, p.get("sigma_y_px", 0.0))):
            if rs:
                v = signal.filtfilt(b, a, rng.standard_normal(tf.size + 400 * os_))[200 * os_:-200 * os_]
                sh[..., k] += s * np.interp(t, tf, v / v.std())
                continue
            v = signal.filtfilt(b, a, rng.standard_normal(spec.frames + 400))[200:-200]
            sh[:, k] += s * v / v.std()
    return sh


def _mode_series(spec: Spec, rng, cx, cy):
    """(F, N, 2) per-disc displacement of the non-catalogue motions (rotation, scale, shear)."""
    t = np.arange(spec.frames) / spec.fps
    d = np.zeros((spec.frames, len(cx), 2))
    e = spec.effects
    sd = e.get("scale_drift")
    if sd:                                  # about the principal point, deterministic
        k1 = sd["amplitude_ppm"] * 1e-6 * (1.0 - np.exp(-t / sd["time_constant_s"]))[:, None]
        d[:, :, 0] += k1 * (cx - (spec.width - 1) / 2)[None]
        d[:, :, 1] += k1 * (cy - (spec.height - 1) / 2)[None]
    for name in ("rotation_wobble", "scale_breathing", "row_shear"):
        if name not in e:
            continue
        p = e[name]
        a = np.sin(2 * math.pi * t / p["period_s"] + rng.uniform(0, 2 * math.pi))[:, None]
        if name == "row_shear":
            d[:, :, 0] += p["amplitude_px_per_row"] * a * (cy - spec.height / 2)[None]
            continue
        px, py = p.get("center_px", ((spec.width - 1) / 2, (spec.height - 1) / 2))
        if name == "rotation_wobble":
            th = p["amplitude_rad"] * a
            d[:, :, 0] += np.cos(th) * (cx - px) - np.sin(th) * (cy - py) - (cx - px)
            d[:, :, 1] += np.sin(th) * (cx - px) + np.cos(th) * (cy - py) - (cy - py)
        else:
            sc = p["amplitude"] * a
            d[:, :, 0] += sc * (cx - px)
            d[:, :, 1] += sc * (cy - py)
    return d


#: RS-170 line timing (the standard, written out here independently of vps_centroid.sim)
LINE_S = 63.5556e-6
ACTIVE_S = 52.6556e-6
SYNC_LEAD_S = 9.4e-6
SYNC_SLEW_V_PER_S = 0.8 * 0.286 / 140e-9
GRAY_PER_VOLT = 255.0 / 1.5


def _pixel_time(H, W):
    i = np.arange(H)
    line = np.where(i % 2 == 0, (i // 2) * LINE_S, 262.5 * LINE_S + (i // 2) * LINE_S)
    return line[:, None] + np.arange(W)[None, :] * (ACTIVE_S / W), line


def _pulse_train(t, p, phase):
    """Trapezoidal pulses (V): ``amplitude_mv`` high for ``duty`` of each cycle, rise ``rise_s``."""
    f = p["frequency_hz"]
    per = 1.0 / f
    tau = np.mod(t + phase * per, per)
    rise = p.get("rise_s", 0.25e-6)
    hi = p.get("duty", 0.1) * per
    up = np.clip(tau / rise, 0, 1) * np.clip((hi - tau) / rise + 1.0, 0, 1)
    return p["amplitude_mv"] * 1e-3 * up


def _flicker_gains(spec: Spec, rng) -> tuple[np.ndarray, dict]:
    """(F,) frame gains of a flickering lamp integrated over each exposure, and the truth in
    the catalogue's terms (the frame gain's depth and beat frequency)."""
    p = spec.effects["illumination_flicker"]
    f, m, te = float(p.get("light_hz", 100.0)), float(p["modulation"]), float(p.get("exposure_s", 0.004))
    phi = rng.uniform(0, 2 * math.pi)
    t = np.arange(spec.frames) / spec.fps
    u = (np.arange(64) + 0.5) / 64 * te                                   # the exposure, 64 points
    g = (1.0 + m * np.cos(2 * math.pi * f * (t[:, None] + u[None, :]) + phi)).mean(1)
    k = round(f / spec.fps)
    # the mean over the exposure of cos: sinc(f te) times the cosine at mid-exposure
    depth = m * abs(np.sinc(f * te))
    return g, {"depth": float(depth), "beat_hz": float(abs(f - k * spec.fps))}


def _pillbox(radius: float) -> np.ndarray:
    """A uniform disc PSF of ``radius`` px (area-sampled on 8 x 8 sub-pixels), summing to 1."""
    L = int(math.ceil(radius + 1))
    sub = (np.arange(8) + 0.5) / 8 - 0.5
    yy = (np.arange(-L, L + 1)[:, None, None, None] + sub[None, None, :, None])
    xx = (np.arange(-L, L + 1)[None, :, None, None] + sub[None, None, None, :])
    k = ((xx * xx + yy * yy) <= radius * radius).mean((2, 3))
    return k / k.sum()


def _area_equivalent_sigma(radius_disc: float, radius_psf: float, h: float = 0.1) -> float:
    """The Gaussian std (px) that shrinks a disc's area at the half-level threshold as much as
    a pillbox PSF of ``radius_psf`` does (a fine grid of ``h`` px; the Gaussian by bisection).
    A pillbox of std s shrinks it ~1.3x as much as a Gaussian of std s (its edge is less steep
    at the rim): what a blur model read from areas finds is this equivalent."""
    from scipy import ndimage
    from scipy.signal import fftconvolve
    if radius_psf <= 0:
        return 0.0
    half = radius_disc + 3 * radius_psf + 2
    c = (np.arange(int(2 * half / h)) + 0.5) * h - half
    xx, yy = np.meshgrid(c, c)
    disc = (xx * xx + yy * yy <= radius_disc ** 2).astype(np.float64)
    k = np.arange(-int(math.ceil(radius_psf / h)) - 1, int(math.ceil(radius_psf / h)) + 2) * h
    kx, ky = np.meshgrid(k, k)
    ker = (kx * kx + ky * ky <= radius_psf ** 2).astype(np.float64)
    want = float((fftconvolve(disc, ker / ker.sum(), mode="same") >= 0.5).sum())
    lo, hi = 0.0, 2.0 * radius_psf
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        a = float((ndimage.gaussian_filter(disc, mid / h) >= 0.5).sum())
        lo, hi = (mid, hi) if a > want else (lo, mid)
    return 0.5 * (lo + hi)


def generate(spec: Spec, path) -> dict:
    """Write the recording to ``path`` (.mcap); return the truth (also in ``path``.truth.json)."""
    rng = np.random.default_rng(spec.seed)
    tgt = load_target()
    dist = 0.5
    f = spec.radius_px * dist / tgt.radius_m
    cam = CameraModel(spec.width, spec.height, f, f, (spec.width - 1) / 2, (spec.height - 1) / 2)
    pts = tgt.points()
    X = pts[:, 0] + spec.offset_px[0] * dist / f
    Y = pts[:, 1] + spec.offset_px[1] * dist / f
    xn, yn = X / dist, Y / dist
    lens = spec.effects.get("lens_distortion")
    if lens:
        r2 = xn * xn + yn * yn
        fac = 1 + lens.get("k1", 0.0) * r2 + lens.get("k2", 0.0) * r2 * r2
        xn, yn = xn * fac, yn * fac
    cx, cy = f * xn + cam.cx, f * yn + cam.cy
    r = spec.radius_px
    shifts = _effect_series(spec, rng)
    per_disc = _mode_series(spec, rng, cx, cy)
    extra_truth = {}
    fl = spec.effects.get("illumination_flicker")
    if fl:
        gains, extra_truth["illumination_flicker"] = _flicker_gains(spec, rng)
    df = spec.effects.get("defocus")
    if df:
        df_phase = rng.uniform(0, 2 * math.pi)
        lo_, hi_ = (_area_equivalent_sigma(spec.radius_px, df["radius_px"] + sg * df["amplitude_px"])
                    for sg in (-1.0, 1.0))
        # the catalogue's convention (vps_centroid.sim.effects.defocus): a pillbox of radius R is
        # the Gaussian whose std moves the half-level contour as much, R / sqrt(3) (the second
        # moment of the PSF along its central chord, R^2 / 3); its per-axis std is R / 2
        extra_truth["defocus"] = {"sigma_px": df["radius_px"] / math.sqrt(3.0),
                                  "amplitude_px": df["amplitude_px"] / math.sqrt(3.0), "period_s": df["period_s"],
                                  "by_std": {"sigma_px": df["radius_px"] / 2.0, "amplitude_px": df["amplitude_px"] / 2.0},
                                  "area_equivalent": {"sigma_px": 0.5 * (hi_ + lo_), "amplitude_px": 0.5 * (hi_ - lo_)}}
    jpeg_q = spec.effects.get("compression", {}).get("quality")
    L = int(math.ceil(r + 4))
    H, W = spec.height, spec.width
    lj = spec.effects.get("line_jitter")
    if lj:
        corr = lj.get("correlation_lines", 0.0)
        if corr > 0:
            k = np.exp(-0.5 * (np.arange(-int(4 * corr) - 1, int(4 * corr) + 2) / corr) ** 2)
            k /= math.sqrt(np.sum(k * k))
        else:
            k = np.ones(1)
    cn = spec.effects.get("coherent_noise")
    lp = spec.effects.get("lowpass")
    if cn or lp:
        pix_t, line_t = _pixel_time(H, W)
        cn_phase = rng.uniform() if cn else 0.0
    if lp:
        bl, al = signal.butter(lp.get("order", 2), lp["cutoff_hz"], fs=W / ACTIVE_S)
        zl = signal.lfilter_zi(bl, al)
    path = Path(path)
    with BagWriter(path) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo")
        for n in range(spec.frames):
            stamp = int(round(1e9 * n / spec.fps)) + 1_000_000_000
            line = np.zeros(H)
            if lj:
                line = np.convolve(rng.standard_normal(H + len(k)), k, mode="same")[:H] * lj["sigma_px"]
            t_frame = n / spec.fps
            if cn:
                # the sync edge of each line, sampled at its slicing instant
                v_sync = _pulse_train(t_frame + line_t - SYNC_LEAD_S, cn, cn_phase)
                line = line - v_sync / SYNC_SLEW_V_PER_S * (W / ACTIVE_S)
            img = np.full((H, W), spec.plate)
            if shifts.ndim == 3:                     # a rolling shutter: every row its own shift
                dx, dy = 0.0, 0.0
                line = line + shifts[n, :, 0]
                dy_rows = shifts[n, :, 1]
            else:
                dx, dy = shifts[n]
                dy_rows = None
            for j in range(len(cx)):
                x0, y0 = int(round(cx[j])) - L, int(round(cy[j])) - L
                ddx, ddy = per_disc[n, j]
                cov = _disc_coverage(cx[j] + dx + ddx, cy[j] + dy + ddy, r, x0, y0, 2 * L + 1, 2 * L + 1,
                                     line[y0:y0 + 2 * L + 1],
                                     dy_rows=None if dy_rows is None else dy_rows[y0:y0 + 2 * L + 1])
                img[y0:y0 + 2 * L + 1, x0:x0 + 2 * L + 1] += cov * (spec.circle - spec.plate)
            if fl:
                img = img * gains[n]
            if df:
                rad = max(df["radius_px"] + df["amplitude_px"] * math.sin(2 * math.pi * t_frame / df["period_s"]
                                                                          + df_phase), 0.0)
                if rad > 0.05:
                    img = cv2.filter2D(img, cv2.CV_64F, _pillbox(rad), borderType=cv2.BORDER_REPLICATE)
            if cn:
                img = img + GRAY_PER_VOLT * _pulse_train(t_frame + pix_t, cn, cn_phase)
            if lp:
                img = signal.lfilter(bl, al, img, axis=1, zi=zl[None, :] * img[:, :1])[0]
            sig = np.maximum(spec.noise_sigma + spec.noise_slope * (img - spec.plate), 0.0)
            img = img + sig * rng.standard_normal(img.shape)
            img8 = np.clip(np.rint(img), 0, 255).astype(np.uint8)
            if jpeg_q is not None:
                ok, buf = cv2.imencode(".jpg", img8, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_q)])
                img8 = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
            bag.write("/camera/image_raw", stamp, image_msg(img8, stamp))
            if n % 15 == 0:
                bag.write("/camera/camera_info", stamp, camera_info_msg(cam, stamp))
    truth = {"effects": spec.effects, "frames": spec.frames, "fps": spec.fps, "seed": spec.seed}
    if extra_truth:
        truth["catalogue_equivalent"] = extra_truth
    Path(str(path) + ".truth.json").write_text(json.dumps(truth, indent=1))
    return truth


def diagnose_recording(path, *, replicas: int = 3, seed: int = 12345, effects=()):
    """The gap diagnosis of a recording written by :func:`generate`, in process, exactly as
    ``vps_analysis gap PATH --replicas R`` runs it (no CLI start-up): the Diagnosis.
    ``effects``: the baseline's own chain, as ``gap --baseline sim.yaml`` gives it."""
    from vps_analysis.bag import open_bag
    from vps_analysis.gap.baseline import make_baseline
    from vps_analysis.gap.diagnose import diagnose
    from vps_analysis.gap.measure import measure
    from vps_centroid.blas import one_blas_thread
    from vps_centroid.target import load_target
    bag = open_bag(path)
    cam, tgt = bag.camera_info(), load_target()
    fr = [(f.stamp_ns, f.image) for f in bag.images()]
    # one BLAS thread, as the batch's workers and the nodes run (vps_centroid.blas): the fits'
    # many small products gain nothing from a second thread, and on a loaded 2-core machine
    # OpenBLAS's spinning threads made a (200, 240) @ (240, 36) product 55x slower (18 ms)
    with one_blas_thread():
        rec = measure((((t - fr[0][0]) * 1e-9, im) for t, im in fr), tgt)
        bl = make_baseline(rec, cam, tgt, effects=effects)
        return diagnose(rec, bl, cam, tgt, replicas=replicas, seed=seed)


def heldout_fall(d) -> float:
    """The held-out gap's fall toward the floor: (before - after) / (before - floor)."""
    h = d.heldout
    return (h["gap_before"] - h["gap_after"]) / (h["gap_before"] - h["floor"])
