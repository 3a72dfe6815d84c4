"""A pattern between features that the chosen effects explain is no "cannot tell" (matrix
row 34: a dropout's step on a 3 x 3 target, named with its offset, start and duration right,
was "cannot tell: a pattern between features, but too few features" from the baseline's z)."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from test_diagnose import FPS, _ctx, _sine  # noqa: E402

from vps_analysis.gap.diagnose import _cannot_tell  # noqa: E402


def test_a_pattern_the_chosen_effects_explain_is_no_cannot_tell():
    ctx = _ctx(_sine(5.0))
    ctx.rec.ids, ctx.A = np.arange(9), tuple(range(0, 9, 2))           # a 3 x 3 target: 5 / 4 per colour
    before = {"spatial_rms": 8.0}
    c = _cannot_tell([], [], ctx, FPS, 2, before, [], True, zs_left={"spatial_rms": 8.0})
    assert c and c[0]["effects"] == ["lens_distortion"]
    assert _cannot_tell([], [], ctx, FPS, 2, before, [], True, zs_left={"spatial_rms": 1.0}) == []
    d = _cannot_tell([], [], ctx, FPS, 2, before, [], True)                        # default: the baseline's z
    assert [x["reason"] for x in d] == [x["reason"] for x in c]
