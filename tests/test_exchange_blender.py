"""Alembic, FBX and .blend through Blender's bpy (its own environment): scenes animated in Blender,
exported by Blender, read back through kinskel; and rigs written by kinskel, imported by Blender. Skipped
where no bpy environment is installed.

One Blender process makes every scene (a tube, the Horse as shape keys, quads whose triangulation
flips, a mesh that loses faces) and one imports kinskel's rig files; the reads run one worker each."""

from __future__ import annotations

import json
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import shared_file
from kinskel.errors import FormatError, InputError
from kinskel.exchange import blender, load

HORSE_STEP = 4  # every 4th frame of the gallop: 13 frames, enough motion, a quick Blender scene
HORSE_FPS = 30

MAKE_SCENES = textwrap.dedent("""
    import sys, bpy, numpy as np
    folder, horse_path, step, horse_fps = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])

    def world_positions(obj):
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mesh = ev.to_mesh()
        p = np.empty(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", p)
        world = np.array(ev.matrix_world)
        ev.to_mesh_clear()
        return p.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]

    def key_shapes(obj, shapes, frames):
        # one shape key per frame, fully on at its frame and off at its neighbours
        obj.shape_key_add(name="basis")
        for k, (shape, frame) in enumerate(zip(shapes, frames)):
            key = obj.shape_key_add(name=f"frame{frame}")
            key.data.foreach_set("co", shape.ravel())
            for f, value in ((frame - 1, 0.0), (frame, 1.0), (frame + 1, 0.0)):
                key.value = value
                key.keyframe_insert("value", frame=f)

    # a tube: shape keys and object motion
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end, scene.render.fps = 1, 6, 12
    bpy.ops.mesh.primitive_cylinder_add(vertices=12, depth=2.0, location=(0.5, 0, 1))
    tube = bpy.context.active_object
    tube.name = "tube"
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
    for frame, x in ((1, 0.5), (6, 1.5)):
        tube.location.x = x
        tube.keyframe_insert("location", index=0, frame=frame)
    truth = []
    for frame in range(1, 7):
        scene.frame_set(frame)
        truth.append(world_positions(tube))
    np.save(folder + "/truth.npy", np.array(truth))
    bpy.ops.wm.alembic_export(filepath=folder + "/tube.abc", start=1, end=6)
    bpy.ops.export_scene.fbx(filepath=folder + "/tube.fbx", bake_anim=True, add_leaf_bones=False)
    bpy.ops.wm.save_as_mainfile(filepath=folder + "/tube.blend")

    # the Horse, Y-up in its .npz, placed upright in Blender's Z-up world as an artist's scene is
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    data = np.load(horse_path)
    shapes = data["vertices"][::step].astype(np.float64) @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])
    mesh = bpy.data.meshes.new("horse")
    mesh.from_pydata(shapes[0].tolist(), [], data["faces"].tolist())
    horse = bpy.data.objects.new("horse", mesh)
    scene.collection.objects.link(horse)
    key_shapes(horse, shapes[1:], range(2, len(shapes) + 1))
    scene.frame_start, scene.frame_end, scene.render.fps = 1, len(shapes), horse_fps
    bpy.ops.wm.alembic_export(filepath=folder + "/horse.abc", start=1, end=len(shapes))
    bpy.ops.export_scene.fbx(filepath=folder + "/horse.fbx", bake_anim=True, add_leaf_bones=False,
                             bake_anim_use_all_actions=False, bake_anim_use_nla_strips=False)
    bpy.ops.wm.save_as_mainfile(filepath=folder + "/horse.blend")

    # three quads in a row; a corner of the first moves across its diagonal, so Blender splits it the
    # other way in frame 3
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 3
    mesh = bpy.data.meshes.new("quads")
    mesh.from_pydata([(x, 0, 0) for x in range(4)] + [(x, 1, 0) for x in range(4)], [],
                     [(i, i + 1, i + 5, i + 4) for i in range(3)])
    quads = bpy.data.objects.new("quads", mesh)
    scene.collection.objects.link(quads)
    quads.shape_key_add(name="basis")
    dart = quads.shape_key_add(name="dart")
    dart.data[1].co = (0.8, 0.95, 0.0)
    for frame, value in ((1, 0.0), (3, 1.0)):
        dart.value = value
        dart.keyframe_insert("value", frame=frame)
    split = []
    for frame in (1, 3):
        scene.frame_set(frame)
        ev = quads.evaluated_get(bpy.context.evaluated_depsgraph_get())
        m = ev.to_mesh()
        m.calc_loop_triangles()
        t = np.empty(len(m.loop_triangles) * 3, dtype=np.int64)
        m.loop_triangles.foreach_get("vertices", t)
        split.append(np.sort(t.reshape(-1, 3), axis=1))
        ev.to_mesh_clear()
    np.save(folder + "/quads_flipped.npy", (split[0] != split[1]).any(axis=1).sum())
    truth = []
    for frame in (1, 2, 3):
        scene.frame_set(frame)
        truth.append(world_positions(quads))
    np.save(folder + "/quads_truth.npy", np.array(truth))
    bpy.ops.wm.save_as_mainfile(filepath=folder + "/quads.blend")

    # a cube that loses faces over its frames
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 5
    bpy.ops.mesh.primitive_cube_add()
    build = bpy.context.active_object.modifiers.new("build", "BUILD")
    build.frame_start, build.frame_duration, build.use_reverse = 1, 4, True
    bpy.ops.wm.save_as_mainfile(filepath=folder + "/build.blend")
""")

IMPORT_RIGS = textwrap.dedent("""
    import sys, json, bpy, numpy as np
    folder = sys.argv[1]
    report = {}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=folder + "/rig.glb")
    mesh = next(o for o in bpy.context.scene.objects if o.type == "MESH" and o.find_armature())
    bpy.context.scene.frame_set(0)
    ev = mesh.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    p = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", p)
    world = np.array(ev.matrix_world)
    np.save(folder + "/glb_rest.npy", p.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3])
    ev.to_mesh_clear()
    report["glb_names"] = sorted([o.name for o in bpy.data.objects] + [a.name for a in bpy.data.actions])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=folder + "/rig.bvh", update_scene_fps=True)
    report["bvh_fps"] = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=folder + "/rig.fbx")
    armature = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    report["fbx_bones"] = [b.name for b in armature.data.bones]
    report["fbx_skinned"] = [o.name for o in bpy.data.objects if o.type == "MESH"
                             and any(m.type == "ARMATURE" for m in o.modifiers)]
    json.dump(report, open(folder + "/report.json", "w"))
""")


RUN_ADDON = textwrap.dedent("""
    import sys, json, bpy, numpy as np
    addon, blend, executable, folder = sys.argv[1:5]
    bpy.ops.wm.open_mainfile(filepath=blend)
    assert "FINISHED" in bpy.ops.extensions.package_install_files(filepath=addon, repo="user_default",
                                                                  enable_on_install=True)
    package = next(name for name in bpy.context.preferences.addons.keys() if name.endswith("kinskel"))
    preferences = bpy.context.preferences.addons[package].preferences
    scene, horse = bpy.context.scene, bpy.data.objects["horse"]
    horse.data.uv_layers.new(name="artist_uv")
    horse.data.materials.append(bpy.data.materials.new("artist_material"))
    bpy.context.view_layer.objects.active = horse

    def frames():
        out = []
        for frame in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(frame)
            ev = horse.evaluated_get(bpy.context.evaluated_depsgraph_get())
            mesh = ev.to_mesh()
            co = np.empty(len(mesh.vertices) * 3)
            mesh.vertices.foreach_get("co", co)
            out.append(co.reshape(-1, 3))
            ev.to_mesh_clear()
        return np.array(out)

    report = {}
    preferences.executable = folder + "/no-such-kinskel"
    try:
        report["missing"] = list(bpy.ops.object.kinskel_extract_rig())
    except RuntimeError as exc:
        report["missing"] = str(exc)
    preferences.executable = executable
    truth = frames()
    report["result"] = list(bpy.ops.object.kinskel_extract_rig(replace=True))
    rigged = frames()
    diagonal = np.linalg.norm(np.ptp(truth[0], axis=0))
    report["rms"] = 100 * float(np.sqrt(np.mean(np.sum((rigged - truth) ** 2, axis=-1)))) / diagonal
    report["kinskel_rms"] = horse["kinskel_rms_percent"]
    rig = bpy.data.objects["horse_rig"]
    report.update(bones=len(rig.data.bones), groups=len(horse.vertex_groups), parent=rig.parent.name,
                  modifiers=[m.type for m in horse.modifiers], shape_keys=horse.data.shape_keys is not None,
                  objects=sorted(o.name for o in bpy.data.objects), action=rig.animation_data.action.name,
                  action_range=list(rig.animation_data.action.frame_range),
                  uvs=[uv.name for uv in horse.data.uv_layers], materials=[m.name for m in horse.data.materials])
    json.dump(report, open(folder + "/addon.json", "w"))
""")


def _run_blender(script, *args, env=None):
    python = blender.bpy_python()
    if python is None:
        pytest.skip("no bpy environment (" + blender.INSTALL_HINT + ")")
    run = subprocess.run([python, "-c", script, *map(str, args)], capture_output=True, text=True, timeout=600,
                         env=env)
    if run.returncode != 0:
        if "No module named 'bpy'" in run.stderr:
            pytest.skip(f"{python} has no bpy")
        raise AssertionError(run.stderr[-2000:])


@pytest.fixture(scope="module")
def blender_scene(tmp_path_factory):
    horse_file = shared_file("horse-gallop.npz")
    folder = tmp_path_factory.mktemp("bpy")
    _run_blender(MAKE_SCENES, folder, horse_file, HORSE_STEP, HORSE_FPS)
    return folder, np.load(folder / "truth.npy")


@pytest.fixture(scope="module")
def horse_truth(horse):
    """The subsampled Horse as Blender was given it, its diagonal and its skeleton."""
    import kinskel

    vertices, faces = horse[0][::HORSE_STEP], horse[1]
    diagonal = float(np.linalg.norm(np.ptp(vertices[0], axis=0)))
    return vertices, faces, diagonal, kinskel.extract(vertices, faces).skeleton


def _same_surface(animation, truth, atol):
    """The positions match the truth up to a renumbering of the vertices (matched at frame 0)."""
    from scipy.spatial import cKDTree
    distance, match = cKDTree(animation.vertices[0]).query(truth[0])
    assert distance.max() < atol and len(np.unique(match)) == truth.shape[1]
    assert np.abs(animation.vertices[:, match] - truth).max() < atol


def _to_y_up(points):
    return points @ blender.Y_UP_TO_Z_UP  # (x, y, z) -> (x, z, -y), the test's own statement of it


@pytest.mark.parametrize("name, options", [("tube.abc", {}), ("tube.blend", {})])
def test_alembic_and_blend_files_read_back(blender_scene, name, options):
    folder, truth = blender_scene
    animation = load(folder / name, **options)  # the .abc at its own 12 fps, from its time sampling
    assert animation.n_frames == 6 and animation.n_vertices == truth.shape[1]
    assert np.allclose(animation.times, np.arange(6) / 12) and animation.meta["fps"] == pytest.approx(12)
    _same_surface(animation, _to_y_up(truth), 1e-5)
    assert len(animation.boundary_edges) == 0  # capped tube, triangulated, closed


def test_alembic_at_another_rate_resamples_the_same_motion(blender_scene):
    folder, truth = blender_scene
    animation = load(folder / "tube.abc", fps=24)  # the file's 1/12 s samples at 24 frames per second
    assert animation.n_frames == 11 and np.allclose(np.diff(animation.times), 1 / 24)
    _same_surface(_every_other(animation), _to_y_up(truth), 1e-5)


def test_alembic_frame_rate_is_the_files(blender_scene, tmp_path):
    folder, _ = blender_scene
    assert blender.alembic_frame_rate(folder / "tube.abc") == pytest.approx(12)
    assert blender.alembic_frame_rate(folder / "horse.abc") == pytest.approx(HORSE_FPS)
    (tmp_path / "junk.abc").write_bytes(b"Ogawa\xff\x00\x01" + b"\x00" * 8)
    assert blender.alembic_frame_rate(tmp_path / "junk.abc") is None


def _every_other(animation):
    from kinskel.animation import Animation
    return Animation(animation.vertices[::2], animation.faces)


def test_fbx_reads_back(blender_scene):
    folder, truth = blender_scene
    animation = load(folder / "tube.fbx")
    assert animation.n_vertices == truth.shape[1]
    assert animation.n_frames == 6 and animation.meta["frames"].tolist() == list(range(1, 7))
    _same_surface(animation, _to_y_up(truth), 1e-5)  # object motion and shape-key animation both come back
    native = load(folder / "tube.fbx", y_up=False)
    _same_surface(native, truth, 1e-5)  # Blender's own axes


@pytest.mark.parametrize("name", ["horse.abc", "horse.fbx", "horse.blend"])
def test_horse_from_blender_gives_the_skeleton_of_the_npz(blender_scene, horse_truth, name):
    import kinskel

    folder, _ = blender_scene
    vertices, faces, diagonal, skeleton = horse_truth
    animation = load(folder / name)
    assert animation.n_frames == len(vertices) and animation.n_vertices == vertices.shape[1]
    assert np.abs(animation.vertices - vertices).max() < 1e-4 * diagonal  # same order, same axes
    if name.endswith(".abc"):
        assert np.allclose(np.diff(animation.times), 1 / HORSE_FPS)
    extracted = kinskel.extract(animation).skeleton
    assert extracted.counts() == skeleton.counts()
    assert np.abs(extracted.positions - skeleton.positions).max() < 1e-4 * diagonal


def test_quads_whose_triangulation_flips_read(blender_scene):
    folder, _ = blender_scene
    assert int(np.load(folder / "quads_flipped.npy")) > 0  # the scene does what the test is about
    animation = load(folder / "quads.blend")
    assert animation.n_frames == 3 and animation.n_faces == 6
    truth = _to_y_up(np.load(folder / "quads_truth.npy"))
    assert np.abs(animation.vertices - truth).max() < 1e-6


def test_changing_connectivity_says_what_changes(blender_scene):
    folder, _ = blender_scene
    with pytest.raises(FormatError, match=r"frame 2: object 'Cube' has \d+ (vertices|polygons), (8|6) in frame 1"):
        load(folder / "build.blend")


def test_frame_range_and_object_choice(blender_scene):
    folder, truth = blender_scene
    part = load(folder / "tube.blend", frame_start=2, frame_end=4, objects=["tube"])
    assert part.n_frames == 3 and part.meta["frames"].tolist() == [2, 3, 4]
    _same_surface(part, _to_y_up(truth[1:4]), 1e-5)
    with pytest.raises(FormatError, match="no mesh objects named cone"):
        load(folder / "tube.blend", objects=["cone"])


def test_rig_files_stand_upright_in_blender_and_fbx_keeps_the_motion(blender_scene, horse_truth):
    """The rig of the Horse read from Alembic, written as .glb, .bvh and .fbx: Blender imports the glb
    upright (height along its Z, on the ground), the BVH at 24 fps exactly, and the FBX with every bone
    and the same motion."""
    import kinskel
    from kinskel.exchange import bvh, gltf
    from kinskel.rig import build_rig

    folder, _ = blender_scene
    vertices, faces, diagonal, _ = horse_truth
    animation = load(folder / "horse.abc")
    rig = build_rig(animation, result=kinskel.extract(animation), iterations=2)
    gltf.export_rig(rig, folder / "rig.glb", name="horse")
    bvh.export_rig(rig, folder / "rig.bvh", times=np.arange(rig.n_frames) / 24.0)
    blender.export_rig(rig, folder / "rig.fbx")
    _run_blender(IMPORT_RIGS, folder)
    report = json.loads((folder / "report.json").read_text())
    rest = np.load(folder / "glb_rest.npy")
    assert np.abs(_to_y_up(rest) - rig.rest_vertices).max() < 1e-4 * diagonal
    assert rest[:, 2].max() - rest[:, 2].min() > 0.6 * diagonal and abs(rest[:, 2].min()) < 0.01 * diagonal
    assert len(set(report["glb_names"])) == len(report["glb_names"])  # armature, mesh, action: distinct
    assert report["bvh_fps"] == 24.0
    assert sorted(report["fbx_bones"]) == sorted(rig.joint_names) and report["fbx_skinned"] == ["rig"]
    moved = load(folder / "rig.fbx")
    assert moved.meta["frames"].tolist() == list(range(1, rig.n_frames + 1))  # FBX time 0 is frame 1
    assert np.abs(moved.vertices - rig.skin()).max() < 1e-4 * diagonal


def test_the_addon_rigs_the_users_own_object(blender_scene, horse_truth, tmp_path):
    """The add-on, installed into bpy as an extension, rigs the Horse's shape-key animation in its
    .blend: the armature, the groups and the modifier on the object itself, which keeps its UVs and
    material, and deforms it as closely as kinskel export says its rig does."""
    import os
    import sys

    import kinskel
    from kinskel.commands.blender_addon import write_addon

    folder, _ = blender_scene
    addon = write_addon(tmp_path / "kinskel.zip")
    executable = tmp_path / "kinskel"  # the kinskel of these tests, as an add-on user would point to it
    executable.write_text(f"#!/bin/sh\nPYTHONPATH={Path(kinskel.__file__).parents[1]} exec {sys.executable} "
                          f"-m kinskel \"$@\"\n")
    executable.chmod(0o755)
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "blender-user")}  # not the user's own
    _run_blender(RUN_ADDON, addon, folder / "horse.blend", executable, tmp_path, env=env)
    report = json.loads((tmp_path / "addon.json").read_text())
    assert "kinskel not found" in str(report["missing"])
    assert report["result"] == ["FINISHED"]
    assert 0 < report["kinskel_rms"] and report["rms"] <= 1.5 * report["kinskel_rms"] + 1e-3
    assert report["bones"] > 20 and report["groups"] == report["bones"] and report["parent"] == "horse"
    assert report["modifiers"] == ["ARMATURE"] and not report["shape_keys"]
    assert report["objects"] == ["horse", "horse_rig"] and report["action"] == "horse_motion"
    assert report["action_range"] == [1.0, float(len(horse_truth[0]))]
    assert report["uvs"] == ["artist_uv"] and report["materials"] == ["artist_material"]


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
