"""sysid pipeline helpers that need no flight: the wing segment's input axis."""

from __future__ import annotations

import numpy as np

from mavpilot.sysid import pipeline


def test_wing_axis_tells_a_pure_pitch_or_roll_mix_from_one_elevon():
    rng = np.random.default_rng(np.random.SeedSequence(3))
    s = np.sin(np.linspace(0.0, 60.0, 600))
    loop = 0.2 * rng.standard_normal(600)            # the other loop's response
    one_elevon = np.column_stack([s / 2, s])          # dA = dL/2, dD = dL
    assert pipeline.wing_axis(one_elevon) == "both"
    assert pipeline.wing_axis(np.column_stack([s, 0.1 * loop])) == "dA"
    assert pipeline.wing_axis(np.column_stack([loop, 2 * s])) == "dD"
