"""Alembic and FBX through Blender's bpy (its own environment): a scene animated in Blender, exported
by Blender, read back through kinskel. Skipped where no bpy environment is installed."""

from __future__ import annotations

import subprocess
import textwrap

import numpy as np
import pytest

from kinskel.errors import FormatError, InputError
from kinskel.exchange import blender, load

MAKE_SCENE = textwrap.dedent("""
    import sys, bpy, numpy as np
    folder = sys.argv[1]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end, scene.render.fps = 1, 6, 12
    bpy.ops.mesh.primitive_cylinder_add(vertices=12, depth=2.0, location=(0.5, 0, 1))
    tube = bpy.context.active_object
    tube.name = "tube"
    # shape keys: exported to Alembic (evaluated) and to FBX (as blend shapes)
    tube.shape_key_add(name="basis")
    bulge = tube.shape_key_add(name="bulge")
    co = np.empty(len(tube.data.vertices) * 3)
    tube.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[:, :2] *= 1.0 + 0.5 * (co[:, 2:] > 0)
    bulge.data.foreach_set("co", co.ravel())
    for frame, value in ((1, 0.0), (6, 1.0)):
        bulge.value = value
        bulge.keyframe_insert("value", frame=frame)
    for frame, x in ((1, 0.5), (6, 1.5)):  # and the object moves
        tube.location.x = x
        tube.keyframe_insert("location", index=0, frame=frame)
    truth = []
    for frame in range(1, 7):
        scene.frame_set(frame)
        ev = tube.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mesh = ev.to_mesh()
        p = np.empty(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", p)
        world = np.array(ev.matrix_world)
        truth.append(p.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3])
        ev.to_mesh_clear()
    np.save(folder + "/truth.npy", np.array(truth))
    bpy.ops.wm.alembic_export(filepath=folder + "/tube.abc", start=1, end=6)
    bpy.ops.export_scene.fbx(filepath=folder + "/tube.fbx", bake_anim=True, add_leaf_bones=False)
    bpy.ops.wm.save_as_mainfile(filepath=folder + "/tube.blend")
""")


@pytest.fixture(scope="module")
def blender_scene(tmp_path_factory):
    python = blender.bpy_python()
    if python is None:
        pytest.skip("no bpy environment (" + blender.INSTALL_HINT + ")")
    folder = tmp_path_factory.mktemp("bpy")
    run = subprocess.run([python, "-c", MAKE_SCENE, str(folder)], capture_output=True, text=True, timeout=300)
    if run.returncode != 0:
        if "No module named 'bpy'" in run.stderr:
            pytest.skip(f"{python} has no bpy")
        raise AssertionError(run.stderr[-2000:])
    return folder, np.load(folder / "truth.npy")


def _same_surface(animation, truth, atol):
    """The positions match the truth up to a renumbering of the vertices (matched at frame 0)."""
    from scipy.spatial import cKDTree
    distance, match = cKDTree(animation.vertices[0]).query(truth[0])
    assert distance.max() < atol and len(np.unique(match)) == truth.shape[1]
    assert np.abs(animation.vertices[:, match] - truth).max() < atol


@pytest.mark.parametrize("name, options", [("tube.abc", {"fps": 12}), ("tube.blend", {})])
def test_alembic_and_blend_files_read_back(blender_scene, name, options):
    folder, truth = blender_scene
    animation = load(folder / name, **options)
    assert animation.n_frames == 6 and animation.n_vertices == truth.shape[1]
    assert np.allclose(animation.times, np.arange(6) / 12)
    _same_surface(animation, truth, 1e-5)
    assert len(animation.boundary_edges) == 0  # capped tube, triangulated, closed


def test_alembic_at_blenders_default_rate_resamples_the_same_motion(blender_scene):
    folder, truth = blender_scene
    animation = load(folder / "tube.abc")  # the file's 1/12 s samples at 24 frames per second
    assert animation.n_frames == 11 and np.allclose(np.diff(animation.times), 1 / 24)
    _same_surface(_every_other(animation), truth, 1e-5)


def _every_other(animation):
    from kinskel.animation import Animation
    return Animation(animation.vertices[::2], animation.faces)


def test_fbx_reads_back(blender_scene):
    folder, truth = blender_scene
    animation = load(folder / "tube.fbx")
    assert animation.n_vertices == truth.shape[1]
    assert animation.n_frames == 6 and animation.meta["frames"].tolist() == list(range(1, 7))
    _same_surface(animation, truth, 1e-5)  # object motion and shape-key animation both come back


def test_frame_range_and_object_choice(blender_scene):
    folder, truth = blender_scene
    part = load(folder / "tube.blend", frame_start=2, frame_end=4, objects=["tube"])
    assert part.n_frames == 3 and part.meta["frames"].tolist() == [2, 3, 4]
    _same_surface(part, truth[1:4], 1e-5)
    with pytest.raises(FormatError, match="no mesh objects named cone"):
        load(folder / "tube.blend", objects=["cone"])


def test_a_file_blender_cannot_import(blender_scene, tmp_path):
    (tmp_path / "junk.abc").write_bytes(b"not alembic at all")
    with pytest.raises(FormatError) as error:
        load(tmp_path / "junk.abc")
    assert "junk.abc" in str(error.value) and "\n" not in str(error.value)


def test_missing_bpy_says_how_to_install_it(tmp_path, monkeypatch):
    (tmp_path / "a.abc").write_bytes(b"")
    monkeypatch.setattr(blender, "bpy_python", lambda: None)
    with pytest.raises(InputError, match=r"needs Blender's bpy module .*pip install bpy .*KINSKEL_BPY_PYTHON"):
        load(tmp_path / "a.abc")
    monkeypatch.setattr(blender, "bpy_python", lambda: str(tmp_path / "no-such-python"))
    with pytest.raises(InputError, match="does not exist"):
        load(tmp_path / "a.abc")


def test_a_python_without_bpy(tmp_path, monkeypatch):
    import sys
    (tmp_path / "a.fbx").write_bytes(b"")
    monkeypatch.setenv(blender.ENV_VAR, sys.executable)
    with pytest.raises(InputError, match="has no bpy module"):
        load(tmp_path / "a.fbx")
