"""Per-feature time series from a recording: centroids re-extracted from the images (any
estimator) or read from a ``centroids`` topic, stamped from the message headers.

Streaming: one frame in memory at a time; the series are float64 arrays (T, F) grown in
blocks. Re-extraction is *tracked* by the core's :class:`vps_centroid.track.FeatureTracker`
(the one the live node uses): a full :func:`vps_centroid.extract.extract` on the first
frame (an *anchor*), when a circle is lost or moves beyond its window, and every
``anchor_every``-th frame; between them each circle is measured in a window around its
predicted position with ``extract``'s own code, so every frame's centroids are the full
extraction's. ``exact=True`` runs the full extraction on every frame.

Features are matched across frames by nearest neighbour to their last known positions
(within 0.4 of the smallest spacing); ids are the target's row-major ids when
:func:`vps_centroid.identify.identify` labels the first anchor, else 0..F-1 in image
order (by y then x).

References
----------
Seed paper section 3.2.2 ("the N recorded centroids were read in").
"""
from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from vps_centroid import _kernels
from vps_centroid.errors import ParameterError, RecordingError
from vps_centroid.extract import ESTIMATORS, ExtractOptions
from vps_centroid.track import FeatureTracker, TrackOptions

from .stats.timebase import TimeBase, regularize, timebase_from_stamps

#: image messages re-extracted from (CompressedImage: jpeg/png, decoded by OpenCV)
_IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")

__all__ = ["FeatureSeries", "series_from_arrays", "series_from_recording", "series_from_images",
           "series_from_centroids", "series_from_simulation"]


@dataclass(frozen=True)
class FeatureSeries:
    """Per-feature series of one recording, in received order.

    Attributes
    ----------
    ids : (F,) int64
    stamps_ns : (T,) int64, header stamps
    x, y : (T, F) float64, px (NaN: feature not found in that frame)
    area : (T, F) float64, px^2
    source : str, where the centroids came from
    estimator : str or None
    truncated : bool, the recording ended early (read up to ``stop_reason``)
    stop_reason : str
    frames_without_features : int
    anchors : int, full extractions (tracked re-extraction)
    warnings : tuple of str
    """

    ids: np.ndarray
    stamps_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    area: np.ndarray
    source: str = ""
    estimator: str | None = None
    truncated: bool = False
    stop_reason: str = ""
    frames_without_features: int = 0
    anchors: int = 0
    warnings: tuple = field(default=())

    def __post_init__(self):
        t = len(self.stamps_ns)
        for name in ("x", "y", "area"):
            v = getattr(self, name)
            if v.shape != (t, len(self.ids)):
                raise ParameterError(f"{name} must have shape {(t, len(self.ids))}, got {v.shape}")

    @property
    def n_frames(self) -> int:
        return int(len(self.stamps_ns))

    def timebase(self, frame_period_s: float | None = None) -> TimeBase:
        return timebase_from_stamps(self.stamps_ns, frame_period_s=frame_period_s)

    def regular(self, frame_period_s: float | None = None):
        """(TimeBase, x, y, area) with the series on the regular frame grid (NaN slots)."""
        tb = self.timebase(frame_period_s)
        return tb, regularize(self.x, tb), regularize(self.y, tb), regularize(self.area, tb)


class _Grow:
    """Row-appendable float64 (T, F) buffer; ``capacity``: the rows expected (a hint, it
    grows past it)."""

    def __init__(self, f: int, capacity: int = 1024):
        self.buf = np.full((max(1, min(int(capacity), 1 << 20)), f), np.nan)
        self.n = 0

    def row(self) -> np.ndarray:
        """The next row (NaN), appended; fill it in place."""
        if self.n == self.buf.shape[0]:
            self.buf = np.vstack([self.buf, np.full_like(self.buf, np.nan)])
        self.n += 1
        return self.buf[self.n - 1]

    def get(self):
        """The rows (the buffer itself when it is full: get is called once, at the end)."""
        return self.buf if self.n == self.buf.shape[0] else self.buf[: self.n].copy()


def series_from_arrays(stamps_ns, x, y, area=None, ids=None, *, source="arrays") -> FeatureSeries:
    """A FeatureSeries from arrays (T,) and (T, F) (or (T,) for one feature)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.ndim == 1:
        x, y = x[:, None], y[:, None]
    a = np.full_like(x, np.nan) if area is None else np.asarray(area, float).reshape(x.shape)
    ids = np.arange(x.shape[1]) if ids is None else np.asarray(ids, np.int64)
    return FeatureSeries(ids, np.asarray(stamps_ns, np.int64), x, y, a, source)


class _Matcher:
    """Nearest-neighbour matching of each frame's blobs to the features' last positions."""

    def __init__(self, ref_xy: np.ndarray):
        self.last = np.asarray(ref_xy, float).copy()
        if len(ref_xy) > 1:
            d, _ = cKDTree(ref_xy).query(ref_xy, k=2)
            self.max_d = 0.4 * float(d[:, 1].min())
        else:
            self.max_d = 20.0

    def match(self, xy: np.ndarray) -> np.ndarray:
        """(F,) index into xy for each feature (-1: not found)."""
        out = np.full(len(self.last), -1)
        if len(xy) == 0:
            return out
        if len(xy) <= 400:      # a target's worth of blobs: all pairs, compiled (cheaper than a tree)
            j, d2 = _kernels.nearest(self.last, np.ascontiguousarray(xy, np.float64))
            d = np.sqrt(d2)
        else:
            d, j = cKDTree(xy).query(self.last, k=1)
        ok = d <= self.max_d
        # one blob for one feature: keep the nearest claimant (the first of equally near ones),
        # all blobs at once: the claimants sorted by blob, then distance (stable: feature order)
        mine = np.flatnonzero(ok)
        if len(mine) > 1 and np.bincount(j[mine]).max() > 1:
            s = mine[np.lexsort((d[mine], j[mine]))]
            ok[s[1:][j[s[1:]] == j[s[:-1]]]] = False
        out[ok] = j[ok]
        self.last[ok] = xy[j[ok]]
        return out


def _reading_order(xy: np.ndarray) -> np.ndarray:
    """Indices of points in reading order: rows split where y jumps by more than half the
    smallest neighbour spacing, then x within a row."""
    if len(xy) < 2:
        return np.arange(len(xy))
    d, _ = cKDTree(xy).query(xy, k=2)
    gap = 0.5 * float(np.min(d[:, 1]))
    by_y = np.argsort(xy[:, 1], kind="stable")
    row = np.concatenate([[0], np.cumsum(np.diff(xy[by_y, 1]) > gap)])
    rows = np.empty(len(xy), np.int64)
    rows[by_y] = row
    return np.lexsort((xy[:, 0], rows))


def _ids_for(first_xy, first_area, target, image_size) -> tuple[np.ndarray, np.ndarray, str]:
    """Order features and give them ids: identification if it works, else image order
    (rows of about equal y, top to bottom, each left to right)."""
    order = _reading_order(first_xy)
    if target is not None:
        try:
            from vps_centroid.identify import identify
            ident = identify(first_xy, target, areas=first_area, image_size=image_size)
        except Exception as err:  # noqa: BLE001 - identification is optional here
            return order, np.arange(len(order)), f"identification failed ({err}); ids are image order"
        if ident:
            return np.asarray(ident.feature_index), np.asarray(ident.ids), ""
        return order, np.arange(len(order)), f"identification failed ({ident.reason}); ids are image order"
    return order, np.arange(len(order)), ""


class _Rows:
    """The per-frame half of :func:`series_from_images`: each frame's blobs (extract's
    ``xy``, ``area``) matched to the features, one row each. One implementation for the
    serial loop and the split one (:func:`_split_series`), which hand it the same blobs.
    ``capacity``: the frames expected (a hint for the table's buffers)."""

    def __init__(self, target, capacity: int | None = None):
        self.target = target
        self.capacity = int(capacity or 1024)
        self.stamps: list = []
        self.X = self.Y = self.A = None
        self.matcher = None
        self.ids = None
        self.warn: list = []
        self.empty = 0
        self.nfeat = 0

    def add(self, stamp_ns: int, xy: np.ndarray, area: np.ndarray, shape) -> None:
        if len(xy) == 0:
            self.empty += 1
            if self.matcher is None:
                self.stamps.append(int(stamp_ns))
                return
        elif self.matcher is None:
            perm, self.ids, w = _ids_for(xy, area, self.target, shape[::-1])
            if w:
                self.warn.append(w)
            self.nfeat = len(perm)
            self.matcher = _Matcher(xy[perm])
            self.X, self.Y, self.A = (_Grow(self.nfeat, self.capacity) for _ in range(3))
            for _ in self.stamps:  # frames before the first with features: NaN rows
                self.X.row(), self.Y.row(), self.A.row()
        self.stamps.append(int(stamp_ns))
        rx, ry, ra = self.X.row(), self.Y.row(), self.A.row()       # NaN: features not found
        if len(xy):
            j = self.matcher.match(xy)
            ok = j >= 0
            jo = j[ok]
            rx[ok] = xy[jo, 0]
            ry[ok] = xy[jo, 1]
            ra[ok] = area[jo]

    def result(self, source, estimator, polarity, anchors) -> FeatureSeries:
        if self.matcher is None:
            raise RecordingError(f"no circles found in any of {len(self.stamps)} frame(s) "
                                 f"(estimator {estimator}, polarity {polarity})")
        warn = list(self.warn)
        if self.empty:
            warn.append(f"{self.empty} frame(s) without any circle")
        return FeatureSeries(np.asarray(self.ids, np.int64), np.asarray(self.stamps, np.int64), self.X.get(),
                             self.Y.get(), self.A.get(), source, estimator, False, "", self.empty, anchors,
                             tuple(warn))


def _extract_options(estimator, polarity, options):
    if estimator not in ESTIMATORS:
        raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    opts = options or ExtractOptions()
    return ExtractOptions(**{**opts.__dict__, "estimator": estimator, "polarity": polarity})


def series_from_images(frames, *, estimator: str = "binary", polarity: str = "bright",
                       options: ExtractOptions | None = None, target=None, exact: bool = False,
                       anchor_every: int = 500, progress: bool = False, total: int | None = None,
                       source: str = "images") -> FeatureSeries:
    """Re-extract per-feature series from an iterable of frames (``.stamp_ns``, ``.image``).

    Parameters
    ----------
    frames : iterable of objects with ``stamp_ns`` (int) and ``image`` (2-D array)
    estimator : {"binary", "weighted", "ellipse"}
    polarity : {"bright", "dark", "auto"}
    options : ExtractOptions, optional (estimator/polarity override its fields)
    target : Target, optional, for row-major ids by identification
    exact : bool, full extraction on every frame (slower)
    anchor_every : int, frames between forced full extractions in tracked mode
    progress : bool, tqdm progress bar on stderr
    """
    opts = _extract_options(estimator, polarity, options)
    ftrack = FeatureTracker(opts, TrackOptions(full_every=1 if exact else max(1, int(anchor_every))))
    rows = _Rows(target, total)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=total, unit="frame", file=sys.stderr, desc="extract", mininterval=1.0)
    try:
        for fr in frames:
            img = fr.image
            f = ftrack.update(img)           # extract's result, tracked between full searches
            rows.add(fr.stamp_ns, f.xy, f.area, img.shape)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return rows.result(source, estimator, polarity, ftrack.full_searches)


def _chunk_features(bag, topic, start_ns, stop_ns, opts, full_every):
    """One span of a split re-extraction: the frames of ``bag`` with log times in
    [start_ns, stop_ns), each one's blobs (the tracker's, so extract's: its first frame is a
    full search). Returns (stamps (n,), counts (n,), xy (M, 2), area (M,), first image shape,
    full searches)."""
    ftrack = FeatureTracker(opts, TrackOptions(full_every=full_every))
    stamps, counts, xys, areas = [], [], [], []
    shape = None
    for fr in _prefetch(bag.images(topic, start_ns=start_ns, stop_ns=stop_ns)):
        f = ftrack.update(fr.image)
        if shape is None:
            shape = fr.image.shape
        stamps.append(int(fr.stamp_ns))
        counts.append(len(f.xy))
        xys.append(np.asarray(f.xy, np.float64).reshape(-1, 2))
        areas.append(np.asarray(f.area, np.float64).reshape(-1))
    xy = np.concatenate(xys) if xys else np.zeros((0, 2))
    area = np.concatenate(areas) if areas else np.zeros(0)
    return np.asarray(stamps, np.int64), np.asarray(counts, np.int64), xy, area, shape, ftrack.full_searches


#: spans per process of a split re-extraction: enough that the processes end together
#: (each takes the next span when it is free) and the table is matched while they run ...
SPANS_PER_WORKER = 16
#: ... and chunks a span at least (about 250 VGA frames): each span's first frame is a full
#: search and each span reads the chunk index once
MIN_SPAN_CHUNKS = 64


def _split_spans(bag, workers: int):
    """Log-time spans [start, stop) splitting the (single, indexed) file's chunks into
    ``workers`` to ``workers * SPANS_PER_WORKER`` spans of about equal chunk counts (at
    least ``MIN_SPAN_CHUNKS``, and 2, each when there are more spans than workers); None
    when it cannot be split (fewer than 2 chunks a process)."""
    if len(bag._files) != 1 or bag.truncated:
        return None
    f = bag._files[0]
    if f.summary is None or len(f.summary.chunk_indexes) < 2 * workers:
        return None
    starts = sorted(ci.message_start_time for ci in f.summary.chunk_indexes)
    k = max(workers, min(workers * SPANS_PER_WORKER, len(starts) // max(2, MIN_SPAN_CHUNKS)))
    cuts = sorted({starts[(j * len(starts)) // k] for j in range(1, k)})
    edges = [None] + cuts + [None]
    return list(zip(edges[:-1], edges[1:]))


def _take(counter, n: int):
    """The next span's index from the processes' shared counter (None when all are taken)."""
    with counter.get_lock():
        k = counter.value
        if k >= n:
            return None
        counter.value = k + 1
    return k


def _span_worker(bag, topic, spans, opts, full_every, counter, results):
    """A split's child process: takes the next span until none is left, and puts
    (index, blobs, None) for each, or (-1, None, why) when it fails. ``bag``: the parent's
    open recording (fork), or its path (spawn: opened here)."""
    try:
        if isinstance(bag, str):
            from .bag import open_bag

            bag = open_bag(bag)
        while (k := _take(counter, len(spans))) is not None:
            results.put((k, _chunk_features(bag, topic, *spans[k], opts, full_every), None))
    except BaseException as err:  # noqa: BLE001 - handed to the parent, which reads serially then
        results.put((-1, None, f"{type(err).__name__}: {err}"))


def _start_method() -> str:
    """fork (Linux) when no other thread runs: the children inherit the imports and the
    compiled kernels and start in milliseconds; else spawn (a fork beside a running thread
    may inherit a lock that thread holds), whose start (imports, kernels: seconds) the
    parent's own spans cover."""
    import multiprocessing as mp
    import threading

    return "fork" if "fork" in mp.get_all_start_methods() and threading.active_count() == 1 else "spawn"


def series_from_centroids(clouds, *, source: str = "centroids") -> FeatureSeries:
    """Per-feature series from an iterable of CentroidCloud (``stamp_ns``, ``ids``, ``xy``,
    ``area``): features keyed by their ``id`` (the node's identification)."""
    stamps, rows = [], []
    all_ids: dict[int, int] = {}
    for c in clouds:
        ids = np.asarray(c.ids, np.int64)
        for i in ids:
            if int(i) not in all_ids:
                all_ids[int(i)] = len(all_ids)
        stamps.append(int(c.stamp_ns))
        rows.append((ids, np.asarray(c.xy, float), np.asarray(c.area, float)))
    if not stamps:
        raise RecordingError("the centroids topic holds no message")
    order = sorted(all_ids)
    col = {i: k for k, i in enumerate(order)}
    T, F = len(stamps), len(order)
    x, y, a = (np.full((T, F), np.nan) for _ in range(3))
    empty = 0
    for t, (ids, xy, ar) in enumerate(rows):
        if len(ids) == 0:
            empty += 1
            continue
        k = np.array([col[int(i)] for i in ids])
        x[t, k], y[t, k], a[t, k] = xy[:, 0], xy[:, 1], ar
    if F == 0:
        raise RecordingError(f"the centroids topic holds {T} message(s) but no feature")
    warn = [f"{empty} centroid message(s) without features"] if empty else []
    seen = np.isfinite(x).sum(axis=0)
    rare = seen < max(2, 0.01 * T)
    if rare.any() and not rare.all():
        warn.append(f"feature id(s) {[int(order[k]) for k in np.flatnonzero(rare)]} seen in fewer than 1 % "
                    "of the frames were left out (spurious blobs or damaged data)")
        keep = ~rare
        order = [i for i, k in zip(order, keep) if k]
        x, y, a = x[:, keep], y[:, keep], a[:, keep]
    warn = tuple(warn)
    return FeatureSeries(np.asarray(order, np.int64), np.asarray(stamps, np.int64), x, y, a, source,
                         None, False, "", empty, 0, warn)


def series_from_recording(path, *, source: str = "auto", estimator: str | None = None,
                          polarity: str = "bright", image_topic: str | None = None,
                          centroids_topic: str = "centroids", target=None, exact: bool = False,
                          max_frames: int | None = None, progress: bool = True,
                          salvage: bool = False, workers: int = 1) -> FeatureSeries:
    """Open a recording and build its per-feature series.

    Parameters
    ----------
    path : .mcap file or rosbag2 directory
    source : {"auto", "images", "centroids"}
        ``auto``: re-extract when an estimator is asked or no centroids topic exists,
        else read the centroids topic.
    estimator : str or None (None: ``binary``, the paper's method, when extracting)
    max_frames : int, optional, stop after this many frames
    salvage : bool
        Skip damaged chunks (each one in ``warnings``) instead of raising
        :class:`~vps_analysis.bag.DamagedChunkError`.
    workers : int
        Processes re-extracting the images (1: this one). With more, a single indexed,
        complete file is split by log time into that many parts, each re-extracted by its
        own tracker (whose first frame is a full search: the tracker's blobs are extract's,
        so every frame's blobs are the serial run's), and the blobs are matched to features
        here in frame order: the same table as ``workers=1``, bit for bit (only ``anchors``
        counts the parts' first frames too). Other recordings, ``max_frames`` and
        ``salvage`` are read serially.

    Raises
    ------
    RecordingError
        Missing/unreadable file, no image and no centroids topic, no frame at all.
    """
    from .bag import TruncatedRecordingWarning, open_bag

    if source not in ("auto", "images", "centroids"):
        raise ParameterError(f"source must be auto, images or centroids, got {source!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncatedRecordingWarning)
        bag = open_bag(path, salvage=salvage)
    topics = bag.topics
    has_c = any(t.lstrip("/") == centroids_topic.lstrip("/") and ty.endswith("PointCloud2")
                for t, ty in topics.items())
    if image_topic is not None:
        # a topic asked for by name must exist and hold images: never fall back silently
        name = bag._resolve(image_topic)
        if topics[name] not in _IMAGE_TYPES:
            raise RecordingError(f"{bag.path.name}: topic {name!r} holds {topics[name]}, not sensor_msgs/msg/Image")
    has_i = any(ty in _IMAGE_TYPES for ty in topics.values())
    if source == "auto":
        source = "images" if (estimator is not None or image_topic is not None or not has_c) else "centroids"
    if source == "centroids" and not has_c:
        raise RecordingError(f"{bag.path.name} has no {centroids_topic!r} PointCloud2 topic "
                             f"(topics: {sorted(topics) or 'none'})")
    if source == "images" and not has_i:
        if has_c:
            raise RecordingError(f"{bag.path.name} has no sensor_msgs/msg/Image topic to re-extract from, but it "
                                 f"has the {centroids_topic!r} topic: use --source centroids (or auto) without "
                                 "--estimator")
        raise RecordingError(f"{bag.path.name} has no sensor_msgs/msg/Image topic and no "
                             f"{centroids_topic!r} topic to analyse (topics: {sorted(topics) or 'none'})")
    total = None
    if source == "centroids":
        it = bag.centroids(centroids_topic)
        name = centroids_topic
        if bag.message_count is not None:
            total = _topic_count(bag, "/" + centroids_topic.lstrip("/")) or _topic_count(bag, centroids_topic)
    else:
        has_raw = any(ty == "sensor_msgs/msg/Image" for ty in topics.values())
        name = bag.topic_of_type("sensor_msgs/msg/Image" if has_raw or image_topic else
                                 "sensor_msgs/msg/CompressedImage", image_topic)
        it = _prefetch(bag.images(name))
        if bag.message_count is not None:
            total = _topic_count(bag, name)
    if max_frames:
        it = _limit(it, max_frames)
        total = min(total, max_frames) if total else max_frames
    if source == "images" and int(workers) > 1 and not max_frames and not salvage:
        fs = _split_series(path, bag, name, estimator or "binary", polarity, target, exact, int(workers))
        if fs is not None:
            w = list(bag.notes) + list(fs.warnings)
            return FeatureSeries(fs.ids, fs.stamps_ns, fs.x, fs.y, fs.area, fs.source, fs.estimator, False, "",
                                 fs.frames_without_features, fs.anchors, tuple(w))
    guard = _Guard(it)
    try:
        if source == "centroids":
            fs = series_from_centroids(_progress(guard, progress, total, "centroids"),
                                       source=f"centroids topic {name}")
        else:
            fs = series_from_images(guard, estimator=estimator or "binary", polarity=polarity,
                                    target=target, exact=exact, progress=progress, total=total,
                                    source=f"images {name}")
    except RecordingError as err:
        if guard.error:
            raise RecordingError(f"{guard.error} (before any usable frame)") from None
        raise RecordingError(f"{bag.path.name}: {err}") from None
    w = list(bag.notes) + list(fs.warnings)
    if guard.error:
        w.insert(0, f"reading stopped at a damaged record: {guard.error}; analysed the "
                    f"{fs.n_frames} frames before it")
    if bag.truncated:
        w.insert(0, f"recording truncated: {bag.stop_reason}; analysed the {fs.n_frames} frames before it")
    return FeatureSeries(fs.ids, fs.stamps_ns, fs.x, fs.y, fs.area, fs.source, fs.estimator,
                         bool(bag.truncated or guard.error), bag.stop_reason or guard.error,
                         fs.frames_without_features, fs.anchors, tuple(w))


def _split_series(path, bag, name, estimator, polarity, target, exact, workers):
    """:func:`series_from_recording`'s image series with the re-extraction split over
    ``workers`` processes (this one and ``workers - 1`` children), None when the recording
    cannot be split or a part failed (the serial path then reads it and reports what it
    finds).

    The file is cut into spans (:func:`_split_spans`); every process takes the next span
    when it is free (a shared counter), so the processes end together even when the
    children start late (spawn). This process matches the finished spans' blobs to the
    features in frame order between its own spans, so little is left to match at the end
    and only the unmatched spans' blobs are held."""
    import multiprocessing as mp
    import queue

    spans = _split_spans(bag, workers)
    if spans is None:
        return None
    opts = _extract_options(estimator, polarity, None)
    full_every = 1 if exact else 500
    method = _start_method()
    ctx = mp.get_context(method)
    counter = ctx.Value("i", 0)
    results = ctx.Queue()
    src = bag if method == "fork" else str(path)        # a forked child has the summary read already
    procs = [ctx.Process(target=_span_worker, args=(src, name, spans, opts, full_every, counter, results),
                         daemon=True, name=f"vps-split-{i + 1}") for i in range(workers - 1)]
    done: dict = {}
    rows = _Rows(target, _topic_count(bag, name))
    state = {"next": 0, "anchors": 0}

    def match_ready():
        while state["next"] in done:
            stamps, counts, xy, area, shape, full = done.pop(state["next"])
            state["anchors"] += full
            off = np.concatenate([[0], np.cumsum(counts)])
            for k in range(len(stamps)):
                rows.add(stamps[k], xy[off[k]:off[k + 1]], area[off[k]:off[k + 1]], shape)
            state["next"] += 1

    def collect(block: bool) -> None:
        while True:
            try:
                k, part, err = results.get(timeout=0.2) if block else results.get_nowait()
            except queue.Empty:
                if block and not any(p.is_alive() for p in procs) and results.empty():
                    raise RuntimeError("a split process ended without its spans") from None
                if block:
                    continue
                return
            if err is not None:
                raise RuntimeError(err)
            done[k] = part
            if block:
                return

    ok = False
    try:
        for p in procs:
            p.start()
        while (k := _take(counter, len(spans))) is not None:
            done[k] = _chunk_features(bag, name, *spans[k], opts, full_every)
            collect(block=False)
            match_ready()
        while state["next"] < len(spans):
            collect(block=True)
            match_ready()
        ok = True
    except Exception:  # noqa: BLE001 - the serial path reads the recording again and says what is wrong
        return None
    finally:
        for p in procs:
            if not ok:
                p.terminate()
            p.join(timeout=5.0)
            if p.is_alive():
                p.terminate()
                p.join()
        results.close()
    try:
        return rows.result(f"images {name}", estimator, polarity, state["anchors"])
    except RecordingError:
        return None                 # no circle anywhere: the serial path says so, as it always does


def _progress(it, show: bool, total: int | None, what: str):
    """``it`` with a tqdm bar on stderr when ``show`` (a terminal)."""
    if not show:
        return it
    from tqdm import tqdm
    return tqdm(it, total=total or None, desc=what, unit="frame", file=sys.stderr, leave=False)


def _topic_count(bag, name: str) -> int | None:
    """Messages on one topic from the MCAP summary statistics (None when unknown)."""
    try:
        total = 0
        for f in bag._files:  # summary statistics of each file
            stats = f.summary.statistics if f.summary is not None else None
            if stats is None:
                return None
            for cid, ch in f.channels.items():
                if ch.topic == name:
                    total += int(stats.channel_message_counts.get(cid, 0))
        return total
    except AttributeError:
        return None


class _Guard:
    """Pass items through; a damaged record mid-file ends the stream, and ``error`` keeps
    why (the frames before it are analysed)."""

    def __init__(self, it):
        self.it = it
        self.error = ""

    def __iter__(self):
        try:
            yield from self.it
        except RecordingError as err:
            from .bag import DamagedChunkError

            if isinstance(err, DamagedChunkError):
                raise                  # corruption is never analysed around silently
            self.error = str(err)


def _prefetch(it, depth: int = 8):
    """Iterate ``it`` in a reader thread, ``depth`` items ahead: decompressing and decoding
    the next frames overlaps the extraction of this one (both release the GIL for most
    of their work). Exceptions reach the consumer; stopping early stops the thread."""
    import queue
    import threading

    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def work():
        try:
            for item in it:
                while not stop.is_set():
                    try:
                        q.put((item, None), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put((done, None))
        except BaseException as err:  # noqa: BLE001 - handed to the consumer
            q.put((done, err))

    th = threading.Thread(target=work, name="vps-reader", daemon=True)
    th.start()
    try:
        while True:
            item, err = q.get()
            if item is done:
                if err is not None:
                    raise err
                return
            yield item
    finally:
        stop.set()
        while th.is_alive():
            try:
                q.get_nowait()
            except queue.Empty:
                th.join(timeout=0.05)


def _limit(it, n):
    for k, v in enumerate(it):
        if k >= n:
            break
        yield v


class _SimFrame:
    """A simulator frame seen as a recorded one (``stamp_ns``, ``image``)."""

    __slots__ = ("stamp_ns", "image")

    def __init__(self, frame):
        self.stamp_ns = int(round(frame.stamp_s * 1e9))
        self.image = frame.image


def series_from_simulation(sim, n_frames: int, *, estimator: str = "binary") -> FeatureSeries:
    """Per-feature series of ``n_frames`` frames of a :class:`vps_centroid.sim.Simulator`,
    measured exactly as a recording's images are (:func:`series_from_images`)."""
    return series_from_images((_SimFrame(f) for f in sim.run(n_frames)), estimator=estimator)
