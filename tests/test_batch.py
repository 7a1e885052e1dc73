import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from kinskel import synth
from kinskel.cli import main
from kinskel.commands.batch import find_inputs, result_names
from kinskel.exchange import npz

SHAPES = ("snake", "hand", "humanoid")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Three small generated animations (one in a subfolder) and one corrupt .npz."""
    root = tmp_path_factory.mktemp("dataset")
    (root / "sub").mkdir()
    for k, shape in enumerate(SHAPES):
        path = root / ("sub" if shape == "humanoid" else "") / f"{shape}.npz"
        npz.export(synth.generate(shape, faces=2000, frames=4, seed=k).animation(), path)
    (root / "broken.npz").write_bytes(b"PK\x03\x04 not a zip archive")
    return root


def read_rows(out: Path) -> dict:
    with open(out / "batch.csv", newline="") as f:
        return {Path(row["output"]).relative_to(out).as_posix(): row for row in csv.DictReader(f)}


def skeleton_docs(out: Path) -> dict:
    docs = {}
    for path in sorted(out.rglob("skeleton.json")):
        doc = json.loads(path.read_text())
        doc.pop("timings")
        docs[path.parent.relative_to(out).as_posix()] = doc
    return docs


def test_failing_input_is_a_row_and_the_batch_resumes(dataset, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["batch", str(dataset), "-o", str(out), "-q", "--jobs", "1"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    errors = captured.err.strip().splitlines()
    assert len(errors) == 1 and "broken.npz" in errors[0] and "not a readable .npz" in errors[0]
    rows = read_rows(out)
    assert sorted(rows) == ["broken", "hand", "snake", "sub/humanoid"]
    assert rows["broken"]["status"] == "failed" and "not a readable .npz" in rows["broken"]["error"]
    assert not (out / "broken").exists()
    for name in ("hand", "snake", "sub/humanoid"):
        row = rows[name]
        assert row["status"] == "done" and row["error"] == ""
        assert row["frames"] == "4" and int(row["nodes"]) == int(row["topological"]) + int(row["motion"])
        assert float(row["seconds"]) > 0
        for file in ("skeleton.json", "fields.npz", "segments.ply", "segments.obj", "deviation.ply"):
            assert (out / name / file).stat().st_size > 0
    doc = json.loads((out / "batch.json").read_text())
    assert doc["format"] == "kinskel-batch" and doc["counts"]["failed"] == 1
    assert [r["status"] for r in doc["inputs"]] == [rows[n]["status"] for n in rows]

    stamps = {name: (out / name / "skeleton.json").stat().st_mtime_ns for name in ("hand", "snake")}
    assert main(["batch", str(dataset), "-o", str(out), "--jobs", "1"]) == 1
    summary = capsys.readouterr().out
    assert "0 done, 3 skipped, 1 failed" in summary and "--overwrite" in summary
    rows = read_rows(out)
    assert [rows[n]["status"] for n in ("hand", "snake", "sub/humanoid", "broken")] == \
        ["skipped"] * 3 + ["failed"]
    assert rows["hand"]["nodes"] and rows["hand"]["frames"] == "4"
    assert all((out / n / "skeleton.json").stat().st_mtime_ns == t for n, t in stamps.items())

    assert main(["batch", str(dataset), "-o", str(out), "-q", "--overwrite", "--persistence", "0.02",
                 "--jobs", "1"]) == 1
    rows = read_rows(out)
    assert [rows[n]["status"] for n in ("hand", "snake", "sub/humanoid")] == ["done"] * 3
    assert json.loads((out / "hand" / "skeleton.json").read_text())["parameters"]["persistence"] == 0.02


def test_cli_exit_codes_and_no_traceback(dataset, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "kinskel", "batch", str(dataset / "broken.npz"),
                           str(dataset / "missing.npz"), "-o", str(tmp_path / "out"), "--jobs", "1"],
                          capture_output=True, text=True)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2 and "broken.npz" in lines[0] and "missing.npz" in lines[1]
    assert "0 done, 0 skipped, 2 failed" in proc.stdout
    empty = tmp_path / "empty"
    empty.mkdir()
    proc = subprocess.run([sys.executable, "-m", "kinskel", "batch", str(empty), "-o", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "no animations found" in proc.stderr and "Traceback" not in proc.stderr


def test_folder_rules(tmp_path):
    data = tmp_path / "data"
    for name in ("walk.npz", "walk.glb", "run.pc2", "run.obj", "notes.txt", ".hidden.npz",
                 "frames/frame_1.obj", "frames/frame_2.obj", "deep/er/jump.npz", "done/skeleton.json",
                 "done/segments.obj", "out/x/segments.obj"):
        (data / name).parent.mkdir(parents=True, exist_ok=True)
        (data / name).write_bytes(b"")
    inputs = find_inputs([str(data), str(data / "walk.npz"), str(tmp_path / "nope.npz")],
                         exclude=[data / "out"])
    assert [p.relative_to(tmp_path).as_posix() for p, _ in inputs] == [
        "data/deep/er/jump.npz", "data/frames", "data/run.pc2", "data/walk.glb", "data/walk.npz", "nope.npz"]
    assert result_names(inputs) == ["deep/er/jump", "frames", "run", "walk-glb", "walk-npz", "nope"]
    # the frames of one animation, given by name: one input named after its folder
    assert result_names(find_inputs([str(data / "frames")])) == ["frames"]
    # a quoted pattern: each match is an input; the same stem in two folders is told apart by a hash
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "walk.npz").write_bytes(b"")
    names = result_names(find_inputs([str(tmp_path / "*" / "walk.npz")]))
    assert len(names) == 2 and len(set(names)) == 2 and all(n.startswith("walk-npz-") for n in names)


def test_point_cache_beside_its_mesh_and_a_frame_folder(dataset, tmp_path):
    from kinskel.exchange import frames, load, obj, pc2

    animation = load(dataset / "snake.npz")
    data = tmp_path / "data"
    data.mkdir()
    pc2.export(animation, data / "walk.pc2")
    obj.export(animation, data / "walk.obj")
    frames.export(animation, data / "walk-frames")
    out = tmp_path / "out"
    assert main(["batch", str(data), "-o", str(out), "-q", "--jobs", "1"]) == 0
    rows = read_rows(out)
    assert sorted(rows) == ["walk", "walk-frames"] and {r["status"] for r in rows.values()} == {"done"}
    docs = skeleton_docs(out)
    assert docs["walk"]["counts"] == docs["walk-frames"]["counts"]
