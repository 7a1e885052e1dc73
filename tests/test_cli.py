import json
import subprocess
import sys

import numpy as np
import pytest

from kinskel import synth
from kinskel.cli import main


@pytest.fixture(scope="module")
def snake_npz(tmp_path_factory):
    path = tmp_path_factory.mktemp("in") / "snake.npz"
    synth.generate("snake", faces=3000, frames=6, seed=2).save(path)
    return path


def test_extract_writes_documented_outputs(snake_npz, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["extract", str(snake_npz), "-o", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    doc = json.loads((out / "skeleton.json").read_text())
    assert doc["format"] == "kinskel-skeleton" and doc["schema_version"] == 1
    assert doc["input"]["frames"] == 6 and doc["parameters"]["persistence"] > 0
    assert doc["kinskel_version"]
    ids = {n["id"] for n in doc["nodes"]}
    for node in doc["nodes"]:
        assert node["kind"] in ("motion", "topological")
        assert len(node["position"]) == 3 and len(node["positions"]) == 6
    assert all(a in ids and b in ids for a, b in doc["edges"])
    assert sum(n["kind"] == "motion" for n in doc["nodes"]) >= 5
    fields = np.load(out / "fields.npz")
    n = np.load(snake_npz)["vertices"].shape[1]
    assert fields["deviation"].shape == fields["f"].shape == fields["segments"].shape == (n,)
    for name in ("segments.ply", "segments.obj", "deviation.ply"):
        assert (out / name).stat().st_size > 0


def test_existing_result_is_not_overwritten(snake_npz, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["extract", str(snake_npz), "-o", str(out), "-q"]) == 0
    before = (out / "skeleton.json").read_bytes()
    assert main(["extract", str(snake_npz), "-o", str(out), "-q", "--persistence", "0.2"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "skeleton.json").read_bytes() == before
    assert main(["extract", str(snake_npz), "-o", str(out), "-q", "--overwrite",
                 "--persistence", "0.2"]) == 0
    assert json.loads((out / "skeleton.json").read_text())["parameters"]["persistence"] == 0.2


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "kinskel", *args], capture_output=True, text=True)


@pytest.mark.parametrize("corrupt, message", [
    (lambda d: d.update(vertices=np.full_like(d["vertices"], np.nan)), "frame 0, vertex 0"),
    (lambda d: d.update(faces=d["faces"] + 10**6), "out of range"),
    (lambda d: d.update(faces=np.zeros((0, 3), np.int32)), "no faces"),
    (lambda d: d.pop("faces"), "missing"),
])
def test_bad_input_gives_one_line_error_and_no_output(snake_npz, tmp_path, corrupt, message):
    data = dict(np.load(snake_npz))
    corrupt(data)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **data)
    out = tmp_path / "out"
    proc = run_cli("extract", str(bad), "-o", str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and str(bad) in lines[0]
    assert "Traceback" not in proc.stderr
    assert not (out / "skeleton.json").exists()


def test_missing_and_unknown_files(tmp_path):
    proc = run_cli("extract", str(tmp_path / "nope.npz"), "-o", str(tmp_path / "o"))
    assert proc.returncode == 2 and "nope.npz" in proc.stderr and "Traceback" not in proc.stderr
    weird = tmp_path / "a.xyz"
    weird.write_text("hello")
    proc = run_cli("extract", str(weird), "-o", str(tmp_path / "o"))
    assert proc.returncode == 2 and "a.xyz" in proc.stderr and "Traceback" not in proc.stderr


def test_every_command_has_help():
    for command in ("extract", "demo", "evaluate"):
        proc = run_cli(command, "--help")
        assert proc.returncode == 0 and "usage" in proc.stdout


def test_demo_runs_and_scores(tmp_path):
    out = tmp_path / "demo"
    proc = run_cli("demo", "-o", str(out), "--faces", "4000", "--frames", "8", "--shape", "snake")
    assert proc.returncode == 0, proc.stderr
    assert "recall" in proc.stdout
    evaluation = json.loads((out / "evaluation.json").read_text())
    assert evaluation
    assert (out / "skeleton.json").exists() and (out / "animation.npz").exists()


@pytest.mark.parametrize("command", ["extract", "batch"])
def test_help_gives_each_parameter_default_once_with_its_range(command):
    proc = run_cli(command, "--help")
    text = " ".join(proc.stdout.split())  # argparse wraps the lines
    assert proc.returncode == 0 and "(default: None)" not in text
    assert "in mean edge lengths (> 0; default 0.5)" in text and text.count("default 0.5") == 1
    assert "(in (0, 1]; default 0.03)" in text and "(default 1)" in text


def test_help_does_not_import_the_heavy_modules():
    """`kinskel --help` builds every sub-command's parser: none may import the stages' dependencies."""
    script = ("import sys, kinskel.cli\nkinskel.cli.build_parser()\n"
              "print(' '.join(m for m in ('numba', 'scipy.signal', 'matplotlib', 'trimesh', 'rich', "
              "'kinskel.pipeline') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == "", proc.stdout + proc.stderr


def test_evaluate_takes_the_result_folder_or_its_skeleton_json(snake_npz, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["extract", str(snake_npz), "-o", str(out), "-q"]) == 0
    assert main(["evaluate", str(out), str(snake_npz), "--json"]) == 0
    from_folder = json.loads(capsys.readouterr().out)
    assert main(["evaluate", str(out / "skeleton.json"), str(snake_npz), "--json"]) == 0
    from_file = json.loads(capsys.readouterr().out)
    assert {**from_file, "skeleton_source": None} == {**from_folder, "skeleton_source": None}
    assert from_folder["cutoff"] == 5.0 and from_folder["positions"]["recall"] > 0
