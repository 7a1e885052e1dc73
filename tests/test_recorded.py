"""Skeletons as recorded by ``tests/recorded/record.py``: a change that is meant to preserve behaviour
(a refactor) must give the same nodes, edges, segments and positions (to 1e-9 of the diagonal) on every
generated case and on every real set of ../shared/data that is present."""

from __future__ import annotations

import numpy as np
import pytest

from recorded.record import OUT, SHARED, SHARED_DATA, SYNTH, cases, extract_case, summarise

RECORDED = np.load(OUT) if OUT.exists() else None
NAMES = [name for name, _ in SYNTH] + ["repaired"] + SHARED


@pytest.fixture(scope="module")
def current():
    return {name: (V, F) for name, V, F in cases()}


@pytest.mark.parametrize("name", NAMES)
def test_same_skeleton_as_recorded(name, current):
    assert RECORDED is not None, f"{OUT} is missing: run python tests/recorded/record.py"
    if name not in current:
        pytest.skip(f"{SHARED_DATA / name}.npz is not available")
    got = summarise(extract_case(*current[name]))
    tolerance = 1e-9 * float(RECORDED[f"{name}/diagonal"])
    for key in ("kinds", "pieces", "edges", "segments", "feature_points"):
        np.testing.assert_array_equal(got[key], RECORDED[f"{name}/{key}"], err_msg=f"{name}: {key}")
    for key in ("positions", "joint_positions"):
        np.testing.assert_allclose(got[key], RECORDED[f"{name}/{key}"], rtol=0, atol=tolerance,
                                   err_msg=f"{name}: {key}")
