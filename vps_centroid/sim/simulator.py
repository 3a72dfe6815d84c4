"""The simulator: a scene, a list of effects and a seed -> a stream of frames with truth.

See :mod:`vps_centroid.sim.effects` for the stages of the video chain and the
volts-to-gray mapping. Same seed, same effects, same scene: byte-identical images.

References
----------
Seed paper sections 3.1-3.2.4.
"""
from __future__ import annotations

import zlib
from collections.abc import Iterator, Sequence

import numpy as np

from ..errors import ParameterError
from .effects import Effect, LineContext, VideoTiming, gray_to_volts, volts_to_gray
from .formation import Formation
from .scene import Frame, Scene, quantize

__all__ = ["Simulator", "effect_rng", "effect_seed"]


def effect_seed(seed: int, effect: Effect, occurrence: int = 0) -> np.random.SeedSequence:
    """The seed sequence of one effect: derived from (seed, effect name, occurrence), so the
    draws do not depend on the other effects or on this effect's parameter values
    (common random numbers)."""
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(zlib.crc32(effect.name.encode()), occurrence))


def effect_rng(seed: int, effect: Effect, occurrence: int = 0, stream: int = 0) -> np.random.Generator:
    """Generator ``stream`` of one effect (0: its main draws; others: auxiliary pools)."""
    ss = effect_seed(seed, effect, occurrence)
    return np.random.default_rng(np.random.SeedSequence(entropy=ss.entropy, spawn_key=ss.spawn_key + (stream,)))


def _normalise_seed(seed) -> int:
    if seed is None:
        return int(np.random.SeedSequence().entropy % (2 ** 63))
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(0, 2 ** 63))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be a whole number >= 0, a Generator or None, got {seed!r}")
    return int(seed)


class Simulator:
    """Render a scene through a chain of effects.

    Parameters
    ----------
    scene : Scene
    effects : sequence of Effect
        Any catalogue effects, in any order (they are applied by stage; within a stage in
        the given order). The same effect may appear more than once.
    seed : int, Generator or None
        Master seed (None: fresh entropy, kept in :attr:`seed` so the run can be redone).
    timing : VideoTiming
        Line timing used by the signal effects.

    Notes
    -----
    Without signal effects only the feature regions are formed (the fast path: ~500
    frames/s at 640 x 480 with 36 circles; with optical blur, whose tails may reach a
    neighbour's region, the regions' coverages are summed pixel by pixel, ~200 frames/s);
    the plate between them is copied from a pool
    of three frames of pre-drawn gray noise read at a random offset per frame, while the
    regions always get fresh draws. With signal effects (``gain``, ``coherent_noise``,
    ``lowpass``) whole lines are formed, since they act along the whole video line;
    ``coherent_noise`` also shifts the lines whose sync edge it hits (its ``line_shifts``),
    added to the motion effects' per-line shifts before formation.

    Common random numbers: every effect draws from its own stream (:func:`effect_rng`), so
    changing one effect's parameters leaves the others' draws alone, and an effect's own
    standard variates do not depend on its parameter values. One exception: the regions
    are sized by the largest possible shift (``ceil`` of the motion effects' bound), and the
    gray noise drawn in them follows that size, so gray-noise draws stay common only while
    that whole-pixel bound does.

    Examples
    --------
    >>> from vps_centroid.sim.effects import LineJitter
    >>> sim = Simulator(Scene.stationary(radius_px=15.0), [LineJitter(sigma_px=0.05)], seed=1)
    >>> frames = list(sim.run(3))
    >>> frames[0].image.shape, len(frames)
    ((480, 640), 3)
    """

    def __init__(self, scene: Scene, effects: Sequence[Effect] = (), *, seed=None,
                 timing: VideoTiming | None = None):
        if not isinstance(scene, Scene):
            raise ParameterError(f"scene must be a Scene, got {type(scene).__name__}")
        effects = tuple(effects)
        for e in effects:
            if not isinstance(e, Effect):
                raise ParameterError(f"effects must be catalogue effects, got {e!r}")
        if sum(hasattr(e, "row_shifts") for e in effects) > 1:
            raise ParameterError("at most one rolling_shutter: a sensor has one readout")
        self.scene = scene
        self.effects = effects
        self.seed = _normalise_seed(seed)
        self.timing = timing or VideoTiming()
        count: dict[str, int] = {}
        self._occ = []
        for e in effects:
            occ = count.get(e.name, 0)
            count[e.name] = occ + 1
            self._occ.append(occ)
        cam = scene.camera
        for e in effects:
            if e.stage == "lens":
                cam = e.distort(cam)
        self.true_camera = cam
        self.max_shift_px = float(sum(e.max_shift_px for e in effects if e.stage == "motion"))
        # signal effects that also shift whole lines (noise on the sync edge: coherent_noise)
        self.max_shift_px += float(sum(e.max_sync_shift_px(self.timing, cam.width) for e in effects
                                       if hasattr(e, "max_sync_shift_px")))
        self._formations: dict[int, Formation] = {}

    def _by_stage(self, stage: str, stream: int = 0):
        """(effect, fresh generator) of every effect of a stage: fresh per call, so runs repeat."""
        return [(e, effect_rng(self.seed, e, o, stream)) for e, o in zip(self.effects, self._occ)
                if e.stage == stage]

    def formation(self, pose_index: int, camera=None) -> Formation:
        """The (cached) formation tables of ``scene.poses[pose_index]``; through ``camera``
        (a time-varying true lens, ``scale_drift``) when given: built afresh, not cached."""
        s = self.scene
        if camera is not None:
            return Formation(camera, s.target, s.poses[pose_index], supersample=s.supersample,
                             method=s.method, max_shift_px=self.max_shift_px, blur_sigma_px=s.blur_sigma_px)
        f = self._formations.get(pose_index)
        if f is None:
            f = Formation(self.true_camera, s.target, s.poses[pose_index], supersample=s.supersample,
                          method=s.method, max_shift_px=self.max_shift_px, blur_sigma_px=s.blur_sigma_px)
            if len(self._formations) > 8:
                self._formations.clear()
            self._formations[pose_index] = f
        return f

    def frame_shifts(self, n_frames: int) -> np.ndarray:
        """(F, 2) float64 whole-frame (dx, dy) px of a run of ``n_frames`` (sum of the
        frame-motion effects). Deterministic given the seed."""
        t = np.arange(n_frames) / self.scene.fps
        total = np.zeros((n_frames, 2))
        for e, r in self._by_stage("motion"):
            if hasattr(e, "frame_shifts"):
                total += e.frame_shifts(t, r)
        return total

    def camera_at(self, t_s: float):
        """The true camera at time ``t_s`` when a lens effect varies in time (``camera_at``,
        e.g. ``scale_drift``), else None (the static :attr:`true_camera`)."""
        timed = [e for e in self.effects if e.stage == "lens" and hasattr(e, "camera_at")]
        if not timed:
            return None
        cam = self.true_camera
        for e in timed:
            cam = e.camera_at(cam, t_s)
        return cam

    def row_shifts(self, n_frames: int):
        """(F, H, 2) float64 per-row (dx, dy) px of a run under a rolling shutter (the motion
        effects' shifts at each row's exposure time), or None without one."""
        shutters = [e for e in self.effects if hasattr(e, "row_shifts")]
        if not shutters:
            return None
        t = np.arange(n_frames) / self.scene.fps
        motion = [(e, r) for e, r in self._by_stage("motion") if hasattr(e, "frame_shifts")]
        return shutters[0].row_shifts(motion, t, self.scene.camera.height)

    def _plate_pool(self, noise_fx, n_pixels: int):
        """Pre-drawn noisy plate for the pixels away from every feature: 3 frames of
        independent draws, read at a random offset per frame (the feature regions always get
        fresh draws). Returns (pool, offset generator) or (None, None) without noise."""
        s = self.scene
        plate, _ = s.levels
        if not noise_fx:
            return None, None
        pool = np.full(3 * n_pixels, plate, dtype=np.float64)
        for e, r in self._by_stage("digitizer", stream=1):
            pool = e.apply_gray(pool, r)
        offsets = self._by_stage("digitizer", stream=2)[0][1]
        return quantize(pool, s.dtype, s.bit_depth), offsets

    def run(self, n_frames: int) -> Iterator[Frame]:
        """Yield ``n_frames`` frames (index 0..n-1, stamp n / fps)."""
        if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
            raise ParameterError(f"frames must be a whole number >= 1, got {n_frames!r}")
        s = self.scene
        H, W = s.camera.height, s.camera.width
        plate, circle = s.levels
        shifts = self.frame_shifts(int(n_frames))
        rows = self.row_shifts(int(n_frames))       # rolling shutter: per-row motion, else None
        line_fx = [(e, r) for e, r in self._by_stage("motion") if hasattr(e, "line_shifts")]
        signal_fx = self._by_stage("signal")
        noise_fx = self._by_stage("digitizer")
        image_fx = self._by_stage("image")          # after quantization (a compressed transport)
        ctx = LineContext(self.timing, 0.0, self.timing.pixel_times(H, W)) if signal_fx else None
        pool, offsets = (None, None) if signal_fx else self._plate_pool(noise_fx, H * W)
        base = quantize(np.full((H, W), plate), s.dtype, s.bit_depth)
        cov = np.zeros((H, W))
        pose_index = {id(p): k for k, p in enumerate(s.poses)}
        for n in range(int(n_frames)):
            pose = s.pose_at(n)
            form = self.formation(pose_index.get(id(pose), min(n, len(s.poses) - 1)), self.camera_at(n / s.fps))
            line = None
            for e, r in line_fx:
                d = e.line_shifts(r, H)
                line = d if line is None else line + d
            if signal_fx:
                ctx.frame_start_s = n / s.fps
                for e, r in signal_fx:
                    if hasattr(e, "line_shifts"):                   # sync disturbed by the signal
                        d = e.line_shifts(ctx, r)
                        line = d if line is None else line + d
            dx, dy = shifts[n]
            if rows is not None:                    # each row's own shift (row 0: the frame's)
                line = rows[n, :, 0] if line is None else line + rows[n, :, 0]
                dx, dy = 0.0, rows[n, :, 1]
            own = None if signal_fx else form.ownership()
            if own is None and not signal_fx and form.blur_sigma_px > 0.0:
                # blurred circles whose tails meet: regions summed pixel by pixel, plate copied
                if pool is not None:
                    o = int(offsets.integers(0, pool.size - H * W + 1))
                    img = pool[o:o + H * W].reshape(H, W).copy()
                else:
                    img = base.copy()
                uidx, inv = form.union()
                c = np.bincount(inv, weights=form.coverage(line, dx, dy).ravel(), minlength=uidx.size)
                np.minimum(c, 1.0, out=c)
                g = plate + c * (circle - plate)
                for e, r in noise_fx:
                    g = e.apply_gray(g, r)
                img.ravel()[uidx] = quantize(g, s.dtype, s.bit_depth)
            elif own is not None:
                # fast path: only the feature regions are formed; the plate is copied
                if pool is not None:
                    o = int(offsets.integers(0, pool.size - H * W + 1))
                    img = pool[o:o + H * W].reshape(H, W).copy()
                else:
                    img = base.copy()
                g = plate + form.coverage(line, dx, dy) * (circle - plate)
                for e, r in noise_fx:
                    g = e.apply_gray(g, r)
                img.ravel()[own[0]] = quantize(g, s.dtype, s.bit_depth).ravel()[own[1]]
            else:
                form.coverage_image(line, dx, dy, out=cov)
                gray = plate + cov * (circle - plate)
                if signal_fx:
                    ctx.frame_start_s = n / s.fps
                    v = gray_to_volts(gray)
                    for e, r in signal_fx:
                        v = e.apply_signal(v, ctx, r)
                    gray = volts_to_gray(v)
                for e, r in noise_fx:
                    gray = e.apply_gray(gray, r)
                img = quantize(gray, s.dtype, s.bit_depth)
            for e, r in image_fx:
                img = e.apply_image(img, r)
            yield Frame(img, form.centres_px.copy(), form.visible.copy(), form.area_centroids_px.copy(),
                        pose, shifts[n].copy(), n, n / s.fps, form.areas_px2.copy())

    def render(self, n_frames: int) -> list[Frame]:
        """All frames of a run, as a list."""
        return list(self.run(n_frames))
