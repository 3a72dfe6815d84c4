"""``vps_analysis budget``: the total centroid error budget of section 3.3.

1. The paper's arithmetic: eq. (3) with sigma_j = 0.01 and sigma_q = 0.033835 gives
   0.03528 px against Table 1's 0.0406 px.
2. Done right: Table 1 holds stds of *moves* (differences of two positions), so the
   quantization part is the std of e(phi + step) - e(phi), not sigma_q; the difference is
   judged against the standard error of the 9-point mean; jitter dithers the quantization
   error (whole-frame model) so averaging jittered frames shrinks its bias.
3. Carried to the pose: position and angle std from the centroid error, the feature
   count and layout, and the target's +-0.006 in tolerance.

With ``--recording`` (a stationary recording) sigma_j and the single-frame jitter are
measured; with ``--stage`` (a translation-stage recording) the moves per feature are
measured, Table 1 style, and set against the prediction.
"""
from __future__ import annotations

import math

from ..cli import CliError, add_estimator_argument, require_path, write_json

NAME = "budget"
HELP = "error budget: eq. (3), section 3.3's arithmetic, moves done right, dithering, pose error"


def add_arguments(p) -> None:
    p.add_argument("--radius", type=float, default=None,
                   help="circle radius (px); default: measured from --recording or --stage (mean blob area), "
                        "else section 3.3's 20 px")
    add_estimator_argument(p, default="binary")
    p.add_argument("--step-px", type=float, default=0.64, help="stage move in px (0.5 mm ~ 0.64 px)")
    p.add_argument("--sigma-j", type=float, default=0.01,
                   help="jitter std of one averaged position (px; paper: 0.01 for 50 images)")
    p.add_argument("--sigma-1", type=float, default=0.0187,
                   help="single-frame jitter std for the dithering (px; camera sync: 0.0187)")
    p.add_argument("--average", type=int, default=50, metavar="M", help="frames averaged per position")
    p.add_argument("--recording", help="stationary recording: measure sigma_j(M) and sigma_1 from it")
    p.add_argument("--stage", help="translation-stage recording: measure the moves per feature")
    add_estimator_argument(p, flag="--estimator-recording",
                           help="re-extract the recordings with this estimator (default: centroids topic)")
    p.add_argument("--distance", type=float, default=0.5, help="target distance for the pose budget (m)")
    p.add_argument("--target", metavar="T.yaml", help="target file for the pose budget")
    p.add_argument("--json", metavar="F")


def _series(path, estimator):
    import sys

    from ..series import series_from_recording
    return series_from_recording(path, estimator=estimator, progress=sys.stderr.isatty())


def run(args) -> int:
    import numpy as np

    from vps_centroid.target import load_target

    from ..budget import (
        dithering_table,
        move_budget,
        moves_from_positions,
        paper_budget,
        plateaus,
        pose_budget,
        quantization_phase_map,
        table1_stats,
    )
    from ..stats import block_std, common_mode

    for path in (args.recording, args.stage):
        if path:
            require_path(path)
    if (args.radius is not None and args.radius < 2) or args.average < 1:
        raise CliError(f"--radius must be >= 2 px and --average >= 1, got {args.radius}, {args.average}")
    series = {k: _series(p, args.estimator_recording) for k, p in (("recording", args.recording),
                                                                    ("stage", args.stage)) if p}
    radius, radius_why = args.radius, "given with --radius"
    for k, fs in series.items():
        area = float(np.nanmean(fs.area))
        r_meas = math.sqrt(area / math.pi)
        if radius is None:
            radius, radius_why = r_meas, (f"measured on the {k} {getattr(args, k)}: mean blob area {area:.1f} px^2 "
                                          f"= pi ({r_meas:.1f} px)^2")
        elif abs(r_meas / radius - 1) > 0.1:
            radius_why += f"; the {k}'s blobs measure {r_meas:.1f} px"
        break
    if radius is None:
        radius, radius_why = 20.0, "section 3.3's value (no recording given; --radius sets it)"
    lines = []
    pb = paper_budget()
    t1 = table1_stats()
    lines.append("Section 3.3 as the paper computes it:")
    lines.append(f"  eq. (3): sqrt(({pb.sigma_j_px} px)^2 + ({pb.sigma_q_px} px)^2) = {pb.predicted_px:.5f} px "
                 f"predicted; "
                 f"Table 1 average std {pb.measured_px:.5f} px; difference {pb.difference_px:.5f} px")
    lines.append(f"  standard error of the 9-point mean {pb.se_px:.4f} px: t = {pb.t:.2f}, p = {pb.p_value:.2f} "
                 f"-> the difference is {'significant' if pb.significant else 'NOT significant'}")
    lines.append(f"  Table 1 average moves by column (1,4,7 | 2,5,8 | 3,6,9): ANOVA p = {t1.column_anova_p:.1e} "
                 "(the columns differ: perspective or stage/camera geometry, not noise)")
    sigma_j, sigma_1 = args.sigma_j, args.sigma_1
    measured = {}
    if args.recording:
        fs = series["recording"]
        tb, x, y, a = fs.regular()
        M = min(args.average, max(tb.n_slots // 3, 1))
        b = block_std(x, y, a, [1, M])
        sigma_1, sigma_j = float(b.std_x[0]), float(b.std_x[-1])
        measured["stationary"] = {"frames": tb.n_frames, "M": M, "sigma_1_px": sigma_1, "sigma_j_px": sigma_j,
                                  "white_expectation_px": sigma_1 / np.sqrt(M)}
        lines.append(f"Measured on {args.recording}: single-frame std x {sigma_1:.4f} px, std of {M}-frame "
                     f"means {sigma_j:.4f} px (white noise would give {sigma_1 / np.sqrt(M):.4f})")
    from ..report.paper import TABLE1_STD_PX
    t1_min, t1_max = float(TABLE1_STD_PX.min()), float(TABLE1_STD_PX.max())
    # Table 1 is the paper's R = 20 px experiment: judged at the paper's radius unless --radius
    # says otherwise; a recording's own radius is used for its own budget and the pose below
    r_paper = args.radius if args.radius is not None else 20.0
    pm = quantization_phase_map(r_paper, args.estimator)
    mb = move_budget(pm, step_px=args.step_px, sigma_j_px=sigma_j, sigma_j1_px=sigma_1)
    why_paper = radius_why if args.radius is not None else "section 3.3's, the radius of Table 1's circles"
    lines.append(f"Done right ({args.estimator}, R = {r_paper:g} px: {why_paper}; moves of {args.step_px} px):")
    lines.append(f"  sigma_q of a position {mb.sigma_q_px:.5f} px (paper's Fig. 2: 0.033835 px at R = 20 px); "
                 f"of a move {mb.sigma_q_move_px:.5f} px = {mb.ratio:.2f} sigma_q")
    lines.append(f"  predicted std of moves sqrt(sigma_q,move^2 + 2 sigma_j^2) = {mb.predicted_move_px:.5f} px; "
                 f"with dithering by {sigma_1:.4f} px jitter {mb.predicted_move_dithered_px:.5f} px")
    lines.append(f"  eq. (3) for one position: {mb.eq3_position_px:.5f} px without dithering, "
                 f"{mb.eq3_dithered_px:.5f} px with it: eq. (3) overstates by {100 * (mb.overstatement - 1):.1f} %")
    dt = dithering_table(pm)
    lines.append("  quantization bias left after averaging jittered frames (whole-frame jitter):")
    lines.append("    " + ", ".join(f"sigma_1 {s:g} px: {v:.4f} px ({100 * f:.0f} %)" for s, v, f in dt))
    zt = (pb.measured_px - mb.predicted_move_px) / pb.se_px
    lines.append(f"  one feature keeps its y phase while the stage moves it in x: its move std ranges "
                 f"{mb.move_std_fixed_phase_p10_px:.4f}-{mb.move_std_fixed_phase_p90_px:.4f} px (10-90 % over "
                 f"phases), as Table 1's stds range {t1_min:.4f}-{t1_max:.4f} px")
    lines.append(f"  Table 1's mean {pb.measured_px:.4f} px is {zt:+.1f} standard errors from the move prediction: "
                 "the real edges were smoother than the ideal pathre16 rendering (the paper's: edge pixels "
                 "sampled on a 16 x 16 sub-pixel grid; defocus acts like a weighted estimator), "
                 "jitter per line dithers more than whole-frame jitter, or the "
                 "9 features' phases happened to be favourable")
    if args.stage:
        fs = series["stage"]
        tb, x, y, a = fs.regular()
        cm = common_mode(x)
        pl = plateaus(cm, min_jump_px=0.25 * args.step_px)
        if len(pl) < 3:
            raise CliError(f"{args.stage}: found {len(pl)} held position(s); a move budget needs >= 3")
        pos = np.array([np.nanmean(x[s:min(s + args.average, e)], axis=0) for s, e in pl])
        mv = moves_from_positions(pos)
        z = (mv["mean_std_px"] - mb.predicted_move_px) / mv["se_px"] if mv["se_px"] > 0 else float("nan")
        measured["stage"] = {"positions": len(pl), "ids": fs.ids, "mean_move_px": mv["mean_move_px"],
                             "std_move_px": mv["std_move_px"], "mean_std_px": mv["mean_std_px"],
                             "se_px": mv["se_px"], "z_vs_prediction": z}
        lines.append(f"Measured on {args.stage}: {len(pl)} held positions, {len(fs.ids)} features; "
                     f"average move {np.mean(mv['mean_move_px']):.4f} px, average std of moves "
                     f"{mv['mean_std_px']:.5f} ± {mv['se_px']:.5f} px (vs predicted {mb.predicted_move_px:.5f}; "
                     f"{z:+.1f} standard errors)")
        for i in range(min(9, len(fs.ids))):
            lines.append(f"    feature {fs.ids[i]:>3}: move {mv['mean_move_px'][i]:.4f} px, "
                         f"std {mv['std_move_px'][i]:.5f} px")
    mb_own = mb
    if abs(radius - r_paper) > 1e-9:
        mb_own = move_budget(quantization_phase_map(radius, args.estimator), step_px=args.step_px,
                             sigma_j_px=sigma_j, sigma_j1_px=sigma_1)
        lines.append(f"This recording (R = {radius:.1f} px: {radius_why}):")
        lines.append(f"  sigma_q of a position {mb_own.sigma_q_px:.5f} px; eq. (3) for one position "
                     f"{mb_own.eq3_position_px:.5f} px without dithering, {mb_own.eq3_dithered_px:.5f} px with it")
    tgt = load_target(args.target) if args.target else None
    total_px = mb_own.eq3_dithered_px
    pose = pose_budget(total_px, target=tgt, radius_px=radius, distance_m=args.distance)
    lines.append(f"Pose ({pose.n_features} features at {args.distance} m, centroid error {total_px:.4f} px; target "
                 f"circle centres within ±0.006 in = ±{0.006 * 25.4:.3f} mm, uniformly distributed):")
    lines.append("  position std x, y, z: " + ", ".join(f"{1e3 * v:.4f}" for v in pose.position_std_m) + " mm; "
                 "rotation std about x, y, z: " + ", ".join(f"{v:.4f}" for v in pose.rotation_std_deg) + " deg")
    lines.append(f"  centroid error alone: z {1e3 * pose.position_std_centroid_only_m[2]:.4f} mm, "
                 f"tilt {pose.rotation_std_centroid_only_deg[0]:.4f} deg; target tolerance alone: z "
                 f"{1e3 * pose.position_std_tolerance_only_m[2]:.4f} mm, tilt "
                 f"{pose.rotation_std_tolerance_only_deg[0]:.4f} deg (a fixed bias of one target: "
                 "averaging frames does not reduce it)")
    out = {"radius_px": radius, "radius_source": radius_why, "paper": pb.__dict__, "table1": t1.__dict__, "moves": mb.to_dict(),
           "dithering": [{"sigma_1_px": s, "sigma_q_px": v, "fraction": f} for s, v, f in dt],
           "measured": measured, "pose": pose.to_dict()}
    write_json(args.json, out)
    if args.json != "-":
        print("\n".join(lines))
    return 0
