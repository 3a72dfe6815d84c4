"""Compact results of the batch analyses: the numbers the fleet table holds, from the dicts
the ``report``, ``gap`` and ``pose`` commands write (``summary.json``, ``gap --json``,
``pose --json``). Pure functions of those dicts; values are plain floats/ints/strings/None.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["compact_report", "compact_gap", "compact_pose", "gap_verdict", "allan_slope", "VERDICTS"]

#: the gap verdicts (DESIGN.md, second-wave interfaces)
VERDICTS = ("explained", "partly explained", "no gap", "unexplained", "cannot tell")


def _f(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def allan_slope(tau, adev) -> float | None:
    """Least-squares slope of log(adev) against log(tau) over all taus with a finite, positive
    deviation: -0.5 for white position noise, about 0 for flicker, > 0 for drift; None with
    fewer than 3 points."""
    t, a = np.asarray(tau, float), np.asarray([np.nan if v is None else v for v in adev], float)
    ok = np.isfinite(t) & np.isfinite(a) & (t > 0) & (a > 0)
    if ok.sum() < 3:
        return None
    return float(np.polyfit(np.log(t[ok]), np.log(a[ok]), 1)[0])


def compact_report(data: dict) -> dict:
    """The fleet table's statistics from a report's ``summary.json`` dict."""
    agg, tb = data["aggregate"], data["extra"]["timebase"]
    al = data["allan"]
    per = data["period_frames"]
    period_s = {k: (_f(per[k]) * tb["frame_period_s"] if per.get(k) and tb.get("frame_period_s") else None)
                for k in ("x", "y")}
    block = data["block_std"]
    noise = data.get("noise") or {}
    sig = [r.get("mean_std") for r in noise.get("regions", []) if r.get("mean_std") is not None]
    return {
        "n_frames": int(tb["n_frames"]), "duration_s": _f(tb["duration_s"]), "rate_hz": _f(tb["rate_hz"]),
        "dropped_frames": int(tb["n_dropped"]), "std_x_px": _f(agg["std_x"]), "std_y_px": _f(agg["std_y"]),
        "std_area_px2": _f(agg["std_area"]),
        "block_std_x_px": _f(block["std_x"][-1]) if len(block["std_x"]) else None,
        "block_M": int(block["M"][-1]) if len(block["M"]) else None,
        "period_x_frames": _f(per.get("x")), "period_y_frames": _f(per.get("y")),
        "period_x_s": period_s["x"], "period_y_s": period_s["y"],
        "allan_slope_x": allan_slope(al["tau_frames"], al["adev_x"]),
        "allan_slope_y": allan_slope(al["tau_frames"], al["adev_y"]),
        "dropouts": len(data.get("dropouts") or []),
        "gray_noise_levels": _f(np.median(sig)) if sig else None,
        "features": len(data.get("features") or []),
        "source": data.get("source"), "truncated": bool(data.get("truncated")),
    }


def gap_verdict(out: dict) -> str:
    """The diagnosis's verdict: its own ``verdict`` when it has one, else from its fields:
    nothing added and nothing unexplained -> ``no gap``; effects added and nothing left ->
    ``explained``; effects added and something left -> ``partly explained``; nothing added
    and something left -> ``unexplained``; a per-frame (moving target) diagnosis without
    these fields -> ``cannot tell``."""
    if out.get("verdict") in VERDICTS:
        return out["verdict"]
    if "diagnosis" not in out or "unexplained" not in out:
        return "cannot tell"
    added, left = bool(out["diagnosis"]), bool(out["unexplained"])
    return {(False, False): "no gap", (True, False): "explained", (True, True): "partly explained",
            (False, True): "unexplained"}[(added, left)]


def compact_gap(out: dict) -> dict:
    """The fleet table's gap columns from a ``gap --json`` dict: verdict, gap numbers, the
    effects added and their fitted parameters as ``{"effect.param": value}``."""
    sel = [e for e in out.get("effects", []) if e.get("selected")]
    params = {}
    for e in sel:
        for k, v in (e.get("params") or {}).items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and _f(v) is not None:
                params[f"{e['name']}.{k}"] = float(v)
    h = out.get("heldout") or {}
    return {
        "verdict": gap_verdict(out), "effects": list(out.get("diagnosis") or []), "params": params,
        "gap": _f(out.get("gap")), "floor": _f(out.get("floor")), "gap_after": _f(out.get("gap_after")),
        "heldout_gap_before": _f(h.get("gap_before")), "heldout_gap_after": _f(h.get("gap_after")),
        "unexplained": out.get("unexplained"), "confounders": [str(c) for c in out.get("confounders") or []],
        "conclusions": [str(c) for c in out.get("conclusions") or []],
        "n_frames": out.get("n_frames"),
    }


def compact_pose(out: dict) -> dict:
    """The fleet table's pose columns from a ``pose --json`` dict: frames with a pose, mean
    position (m), frame-to-frame std (mm), median reported per-frame std (mm), median
    reprojection rms (px), number of averaged blocks and the std of their positions (mm)."""
    frames = out["frames"]
    ok = [f for f in frames if f["position"] is not None]
    res = {"pose_frames": len(frames), "pose_with_pose": len(ok), "pose_blocks": len(out["averaged"])}
    if ok:
        pos = np.array([f["position"] for f in ok])
        sd = np.sqrt(np.median([np.diag(f["covariance"])[:3] for f in ok], axis=0))
        rms = np.median([f["reprojection_rms_px"] for f in ok])
        for k, ax in enumerate("xyz"):
            res[f"pose_mean_{ax}_m"] = float(pos[:, k].mean())
            res[f"pose_std_{ax}_mm"] = float(pos[:, k].std() * 1e3)
            res[f"pose_reported_std_{ax}_mm"] = float(sd[k] * 1e3)
        res["pose_reproj_rms_px"] = float(rms)
    return res
