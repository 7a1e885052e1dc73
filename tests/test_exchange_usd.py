"""USD through usd-core: meshes with time-sampled points read (Z-up stages turned Y-up, polygons
triangulated, skinned meshes baked), rigs written as UsdSkel that USD's own checks accept and whose
skinning UsdSkel reproduces. Skipped where usd-core is not installed."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

pxr = pytest.importorskip("pxr", reason="usd-core is not installed (pip install 'kinskel[usd]')")
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt  # noqa: E402

import kinskel  # noqa: E402
from kinskel.errors import FormatError, InputError  # noqa: E402
from kinskel.exchange import load, usd  # noqa: E402
from kinskel.rig import build_rig  # noqa: E402
from kinskel.synth import generate  # noqa: E402


@pytest.fixture(scope="module")
def rigged():
    creature = generate("quadruped", faces=2000, frames=6, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(creature.vertices, creature.faces)
    rig = build_rig(creature.vertices, creature.faces, result, iterations=2)
    rig.times = np.arange(rig.n_frames) / 30.0
    return rig, float(np.linalg.norm(np.ptp(rig.rest_vertices, axis=0)))


def _write_points_stage(path, up_axis="Z", orientation=None):
    """A stage with a moving Xform over a mesh of a quad and a pentagon whose points are time-sampled
    at codes 10, 12, 14 (30 per second); returns the expected (T, n, 3) world positions (stage axes)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up_axis)
    stage.SetTimeCodesPerSecond(30)
    mover = UsdGeom.Xform.Define(stage, "/World")
    translate = mover.AddTranslateOp()
    mesh = UsdGeom.Mesh.Define(stage, "/World/Shape")
    rest = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2.5, 0.5, 0.2], [2, 1, 0]], float)
    mesh.CreateFaceVertexCountsAttr([4, 5])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3, 1, 4, 5, 6, 2])
    if orientation:
        mesh.CreateOrientationAttr(orientation)
    expected = []
    for k, code in enumerate((10.0, 12.0, 14.0)):
        points = rest + [0, 0, 0.1 * k] * (rest[:, :1] > 1)
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)), code)
        translate.Set(Gf.Vec3d(0.5 * k, 0, 0), code)
        expected.append(points + [0.5 * k, 0, 0])
    UsdGeom.Mesh.Define(stage, "/World/Guide").CreatePurposeAttr(UsdGeom.Tokens.guide)  # not read
    stage.GetRootLayer().Save()
    return np.array(expected)


@pytest.mark.parametrize("suffix", [".usda", ".usdc", ".usd"])
def test_time_sampled_points_and_transforms_read_in_y_up(tmp_path, suffix):
    path = tmp_path / f"shape{suffix}"
    expected = _write_points_stage(path)
    animation = load(path)
    assert animation.n_frames == 3 and np.allclose(animation.times, [10 / 30, 12 / 30, 14 / 30])
    y_up = expected @ usd._Z_UP_TO_Y_UP  # (x, y, z) -> (x, z, -y)
    assert np.abs(animation.vertices - y_up).max() < 1e-6
    assert animation.meta["up_axis"] == "Z" and animation.meta["prims"] == ["/World/Shape"]
    assert animation.n_faces == 2 + 3  # a quad and a pentagon, fanned
    assert np.abs(load(path, y_up=False).vertices - expected).max() < 1e-6
    resampled = load(path, fps=30)  # every time code from 10 to 14
    assert resampled.n_frames == 5 and np.abs(resampled.vertices[2] - y_up[1]).max() < 1e-6


def test_usdz_reads_and_left_handed_faces_turn(tmp_path):
    from pxr import Sdf, UsdUtils

    expected = _write_points_stage(tmp_path / "shape.usdc", up_axis="Y", orientation="leftHanded")
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(tmp_path / "shape.usdc")), str(tmp_path / "s.usdz"))
    animation = load(tmp_path / "s.usdz")
    assert np.abs(animation.vertices - expected).max() < 1e-6  # a Y-up stage as it is
    right = load(tmp_path / "shape.usdc")
    assert np.array_equal(animation.faces, right.faces)
    plain = tmp_path / "plain.usda"
    _write_points_stage(plain, up_axis="Y")
    assert np.array_equal(load(plain).faces, right.faces[:, ::-1])


def test_triangulate_polygons():
    faces = usd.triangulate_polygons([3, 4, 2], [0, 1, 2, 3, 4, 5, 6, 7, 8])
    assert faces.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6]]  # the 2-gon has no triangle


def _validation_errors(path):
    """USD's own checks of a file: UsdUtils.ComplianceChecker where usd-core has it, else the
    UsdValidation validators that replaced it (usdchecker's) in newer releases."""
    from pxr import UsdUtils

    if hasattr(UsdUtils, "ComplianceChecker"):
        checker = UsdUtils.ComplianceChecker()
        checker.CheckCompliance(str(path))
        return list(checker.GetErrors()) + list(checker.GetFailedChecks())
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
    return [f"{e.GetName()}: {e.GetMessage()}" for e in errors
            if e.GetType() in (UsdValidation.ValidationErrorType.Error, UsdValidation.ValidationErrorType.Warn)]


@pytest.mark.parametrize("suffix", [".usda", ".usdz"])
def test_rig_passes_usds_checks(rigged, tmp_path, suffix):
    rig, diagonal = rigged
    path = usd.export_rig(rig, tmp_path / f"rig{suffix}")
    assert _validation_errors(path) == []
    assert np.abs(load(path).vertices - rig.skin()).max() < 1e-4 * diagonal  # a package reads too


def test_rig_stage_layout(rigged, tmp_path):
    rig, _ = rigged
    stage = Usd.Stage.Open(str(usd.export_rig(rig, tmp_path / "rig.usd")))
    assert stage.GetTimeCodesPerSecond() == 30 and UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, rig.n_frames - 1)
    root = stage.GetDefaultPrim()
    assert root.IsA(UsdSkel.Root)
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath(f"{root.GetPath()}/Skeleton"))
    topology = UsdSkel.Topology(skeleton.GetJointsAttr().Get())
    assert topology.Validate()[0] and len(topology) == rig.n_joints
    animation = UsdSkel.Animation(stage.GetPrimAtPath(f"{root.GetPath()}/Skeleton/Motion"))
    assert animation.GetTranslationsAttr().GetTimeSamples() == list(range(rig.n_frames))
    assert animation.GetRotationsAttr().GetNumTimeSamples() == rig.n_frames
    binding = UsdSkel.BindingAPI(stage.GetPrimAtPath(f"{root.GetPath()}/Mesh"))
    assert binding.GetJointIndicesPrimvar().GetElementSize() == 4
    assert sorted(skeleton.GetJointNamesAttr().Get()) == sorted(rig.joint_names)


def test_usdskel_baking_reproduces_the_rigs_skinning(rigged, tmp_path):
    rig, diagonal = rigged
    path = usd.export_rig(rig, tmp_path / "rig.usdc")
    stage = Usd.Stage.Open(str(path))
    assert UsdSkel.BakeSkinning(stage.Traverse())
    points = UsdGeom.Mesh(stage.GetPrimAtPath("/Rig/Mesh")).GetPointsAttr()
    baked = np.array([np.asarray(points.Get(t)) for t in range(rig.n_frames)])
    assert np.abs(baked - rig.skin()).max() < 1e-4 * diagonal
    read = load(path)  # the reader bakes a skinned mesh the same way, without touching the file
    assert np.abs(read.vertices - rig.skin()).max() < 1e-4 * diagonal
    assert np.allclose(read.times, rig.times)


def test_reposed_motion_and_times(rigged, tmp_path):
    rig, diagonal = rigged
    transforms = rig.transforms[::-1]
    path = usd.export_rig(rig, tmp_path / "back.usda", transforms=transforms, times=np.arange(6) / 12.0)
    read = load(path)
    assert np.abs(read.vertices - rig.skin()[::-1]).max() < 1e-4 * diagonal
    assert Usd.Stage.Open(str(path)).GetTimeCodesPerSecond() == 12


def test_cli_export_format_usd(tmp_path):
    from kinskel.exchange import npz

    creature = generate("snake", faces=1500, frames=5, seed=4)
    npz.export(creature.animation(), tmp_path / "snake.npz")
    out = tmp_path / "snake-skeleton"
    from kinskel.cli import main

    assert main(["extract", str(tmp_path / "snake.npz"), "-o", str(out), "-q"]) == 0
    assert main(["export", str(out), "--format", "usd", "-q"]) == 0
    assert load(out / "rig.usd").n_frames == 5


def test_bad_files(tmp_path, monkeypatch):
    (tmp_path / "junk.usda").write_text("#usda 1.0\nthis is not usd\n")
    with pytest.raises(FormatError, match=r"junk.usda: not a readable USD file") as error:
        load(tmp_path / "junk.usda")
    assert "\n" not in str(error.value)
    empty = Usd.Stage.CreateNew(str(tmp_path / "empty.usda"))
    empty.GetRootLayer().Save()
    with pytest.raises(FormatError, match="has no meshes"):
        load(tmp_path / "empty.usda")
    monkeypatch.setitem(sys.modules, "pxr", None)  # as if usd-core were not installed
    with pytest.raises(InputError, match=r"needs Pixar.s usd-core for USD files: pip install usd-core"):
        load(tmp_path / "junk.usda")


def test_batch_takes_usd_files():
    from kinskel.commands.batch import ANIMATION_SUFFIXES

    assert set(usd.READERS) <= set(ANIMATION_SUFFIXES)
