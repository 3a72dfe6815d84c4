"""Signal-stage effects (lowpass, coherent_noise) on the matrix's scenes: the causes of the
failures found in the scene x effect matrix (test/gap/matrix.py), each against ground truth."""
from vps_analysis.gap.verdict import decide


def test_explained_needs_the_held_out_gap_to_fall_ninety_percent_toward_the_floor():
    """Matrix row 90 (a 6 MHz cable on VGA, fitted at 6.01 MHz): its held-out gap was 0.864,
    under floor_hi 1.607 before the cable, and fell to 0.766 against a floor of 0.661 (48 %
    of the way): the held-out data do not confirm the cable, so not `explained`. Row 113 (1.5
    MHz, 20.4 -> 0.82, floor 0.46: 98 %) is."""
    assert decide(["lowpass"], 0.864, 0.766, 1.607, [], heldout_floor=0.661) == "partly explained"
    assert decide(["lowpass"], 0.60, 0.55, 1.607, [], heldout_floor=0.661) == "partly explained"
    assert decide(["lowpass"], 20.4, 0.82, 1.27, [], heldout_floor=0.46) == "explained"
    # without a held-out floor (the moving-target diagnosis) the rule is floor_hi alone
    assert decide(["lens_distortion"], 0.864, 0.766, 1.607, []) == "explained"
