"""``vps_analysis extract IMAGES...``: circle features of image files."""
from __future__ import annotations

import sys
from pathlib import Path

from ..cli import add_estimator_argument, require_path, write_json

NAME = "extract"
HELP = "find circles in image files and print their sub-pixel centroids"
#: at most this many features are printed as a table (more: the count; --json has all)
TABLE_MAX = 50


def add_arguments(p) -> None:
    from vps_centroid.extract import ExtractOptions

    p.add_argument("images", nargs="+", metavar="IMAGE", help="image files (PNG, JPEG, TIFF, ...)")
    p.add_argument("--target", metavar="T.yaml",
                   help="target file: sets the polarity and keeps only features that fit its grid")
    add_estimator_argument(p, default="weighted")
    p.add_argument("--polarity", choices=("bright", "dark", "auto"),
                   help="bright circles on dark (default), dark on bright, or try both")
    p.add_argument("--threshold", default="auto", help="gray level, or 'auto' (midway, section 3.2.1)")
    p.add_argument("--min-area", type=float, default=ExtractOptions.min_area_px, help="px^2")
    p.add_argument("--max-area", type=float, default=ExtractOptions.max_area_px, help="px^2")
    p.add_argument("--overlay", metavar="DIR", help="write each image with what was found drawn on it")
    p.add_argument("--json", metavar="F", help="write features as JSON to F ('-' for stdout)")


def read_image(path: str):
    """The image of a file, read safely (:func:`vps_centroid.image.read_image_file`)."""
    from vps_centroid.image import read_image_file

    return read_image_file(path)


def draw_overlay(image, feats, path: Path, labels=None) -> None:
    import cv2

    vis = image.copy()
    if vis.ndim == 2:
        vis = cv2.cvtColor(vis if vis.dtype == "uint8" else (vis >> 8).astype("uint8"), cv2.COLOR_GRAY2BGR)
    for n, (x, y) in enumerate(feats.xy):
        r = max(3, int(round((feats.area[n] / 3.14159) ** 0.5)))
        c = (int(round(x * 16)), int(round(y * 16)))
        cv2.circle(vis, c, r * 16, (0, 0, 255), 1, cv2.LINE_AA, shift=4)
        cv2.drawMarker(vis, (int(round(x)), int(round(y))), (0, 255, 0), cv2.MARKER_CROSS, 6, 1)
        if labels is not None:
            cv2.putText(vis, str(labels[n]), (int(x) + 4, int(y) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.3,
                        (255, 0, 0), 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), vis)


def feature_table(feats, ids=None) -> list[str]:
    """``id x y area`` lines of the features (px, px, px^2); ids are the target's when
    identified, else the extraction order."""
    lines = [f"  {'id':>4} {'x (px)':>10} {'y (px)':>10} {'area (px^2)':>12}"]
    for n, (x, y) in enumerate(feats.xy):
        i = int(ids[n]) if ids is not None and len(ids) == len(feats) else n
        lines.append(f"  {i:>4} {x:10.3f} {y:10.3f} {feats.area[n]:12.1f}")
    return lines


def polarity_hint(img, opts, feats) -> str:
    """A hint when the other polarity finds clearly more circles (e.g. dark circles read
    as bright: one blob, the plate), else ''."""
    from dataclasses import replace

    from vps_centroid.extract import extract

    other = "dark" if opts.polarity == "bright" else "bright"
    alt = extract(img, replace(opts, polarity=other))
    if len(alt) >= 4 and len(alt) >= 3 * max(len(feats), 1):
        return (f"--polarity {other} finds {len(alt)} features ({opts.polarity}: {len(feats)}): the circles "
                f"look {other} on a {'light' if other == 'dark' else 'dark'} plate")
    return ""


def run(args) -> int:
    from vps_centroid.extract import ExtractOptions, extract
    from vps_centroid.target import load_target

    for path in args.images:                       # a mistyped path fails before any work
        require_path(path, "image file")
    target = load_target(args.target) if args.target else None
    polarity = args.polarity or (target.polarity if target else "bright")
    threshold = args.threshold if args.threshold == "auto" else float(args.threshold)
    opts = ExtractOptions(estimator=args.estimator, polarity=polarity, threshold=threshold,
                          min_area_px=args.min_area, max_area_px=args.max_area)
    out = []
    for path in args.images:
        img = read_image(path)
        feats = extract(img, opts)
        ids = None
        if target is not None:
            feats, ids = _fit_to_target(feats, target, (img.shape[1], img.shape[0]))
        entry = {"path": path, "features": feats.to_dicts(), "reason": feats.reason}
        if ids is not None:
            for d, i in zip(entry["features"], ids):
                d["id"] = int(i)
        hint = polarity_hint(img, opts, feats) if args.polarity is None and target is None else ""
        if hint:
            entry["hint"] = hint
        out.append(entry)
        if args.overlay:
            draw_overlay(img, feats, Path(args.overlay) / (Path(path).stem + "_overlay.png"), ids)
        if args.json != "-":
            extra = f" ({feats.reason})" if feats.reason else ""
            print(f"{path}: {len(feats)} features{extra}")
            if 0 < len(feats) <= TABLE_MAX:
                print("\n".join(feature_table(feats, ids)))
            elif len(feats) > TABLE_MAX:
                print(f"  (more than {TABLE_MAX}: not listed; --json F writes every feature)")
        if hint:
            print(f"hint: {path}: {hint}", file=sys.stderr)
    write_json(args.json, {"images": out})
    return 0


def _fit_to_target(feats, target, image_size):
    """Keep the features that identification assigns to the target's grid (when the
    identification module is available), with their ids; the image's own size places a
    partial view by the image border."""
    try:
        from vps_centroid.identify import identify
    except ImportError:
        return feats, None
    ident = identify(feats, target, image_size=image_size)
    if ident.reason is not None:
        return feats.__class__.empty(feats.estimator, feats.polarity,
                                     f"target not identified: {ident.reason}", feats.levels), []
    return feats.select(ident.feature_index), ident.ids
