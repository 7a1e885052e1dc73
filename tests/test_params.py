"""``ExtractParams`` checks every value where it enters (kinskel.params)."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

import kinskel
from kinskel import ExtractParams, ParameterError
from kinskel.params import Choice, Flag, Range, rule_of


def test_the_defaults_pass_their_own_rules():
    params = ExtractParams()
    for fld in dataclasses.fields(params):
        assert rule_of(fld.name).check(fld.default) == fld.default, fld.name


@pytest.mark.parametrize("name, value, message", [
    ("contour_spacing", 0, "contour_spacing=0: must be > 0 (mean edge lengths of frame 0; 0.5 by default)"),
    ("contour_spacing", float("inf"), "contour_spacing=inf: must be > 0"),
    ("persistence", -0.01, "persistence=-0.01: must be in [0, 1] (fraction of the geodesic diameter; "
                           "0.01 by default)"),
    ("boundary_prominence", -1, "boundary_prominence=-1: must be in [0, 1]"),
    ("boundary_smoothing", float("nan"), "boundary_smoothing=nan: must be in [0, 1]"),
    ("feature_radius", 0.0, "feature_radius=0.0: must be in (0, 1]"),
    ("feature_tolerance", "0.1", "feature_tolerance='0.1': must be in [0, 1]"),
    ("deviation_rings", 1.5, "deviation_rings=1.5: must be an integer >= 1"),
    ("deviation_rings", True, "deviation_rings=True: must be an integer >= 1"),
    ("geodesic", "fast", "geodesic='fast': must be one of 'heat', 'dijkstra' ('heat' by default)"),
    ("deviation", "Eq1", "deviation='Eq1': must be one of 'variance', 'paper'"),
    ("fold_maxima", "no", "fold_maxima='no': must be True or False (True by default)"),
    ("min_piece_area", 1.5, "min_piece_area=1.5: must be in [0, 1] (fraction of the surface area"),
])
def test_a_bad_value_is_a_one_line_error_naming_the_parameter_and_its_range(name, value, message):
    with pytest.raises(ParameterError) as caught:
        ExtractParams(**{name: value})
    assert str(caught.value).startswith(message) and "\n" not in str(caught.value)
    assert caught.value.name == name and caught.value.value is value
    assert isinstance(caught.value, ValueError)  # what extract raised for a bad choice before


def test_extract_checks_its_overrides_before_any_work():
    vertices, faces = np.repeat(np.eye(3)[None], 2, axis=0), np.array([[0, 1, 2]])
    with pytest.raises(ParameterError, match=r"contour_spacing=0: must be > 0"):
        kinskel.extract(vertices, faces, contour_spacing=0)
    with pytest.raises(ParameterError, match=r"geodesic='fast'"):
        kinskel.extract(vertices, faces, geodesic="fast")
    with pytest.raises(ParameterError, match=r"persistence=-1"):
        kinskel.extract(vertices, faces, params=ExtractParams(persistence=-1))


def test_values_are_normalised_to_python_types():
    params = ExtractParams(persistence=0, contour_spacing=np.float32(0.25), deviation_rings=np.int64(2),
                           fold_maxima=np.bool_(False))
    assert params.to_dict()["persistence"] == 0.0 and type(params.persistence) is float
    assert type(params.contour_spacing) is float and params.deviation_rings == 2
    assert type(params.deviation_rings) is int and params.fold_maxima is False
    assert ExtractParams(**params.to_dict()) == params


def test_the_error_survives_a_worker_process():
    error = pickle.loads(pickle.dumps(ParameterError("persistence", -1, "must be in [0, 1]")))
    assert str(error) == "persistence=-1: must be in [0, 1]" and error.name == "persistence"


def test_rules_describe_themselves():
    assert Range(0.0, low_open=True).describe() == "> 0"
    assert Range(0.0, 1.0, low_open=True).describe() == "in (0, 1]"
    assert Range(1, integer=True).describe() == "an integer >= 1"
    assert Choice(("a", "b")).describe() == "one of 'a', 'b'"
    assert Flag().check(1) is None and Flag().check(True) is True
