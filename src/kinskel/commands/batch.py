"""``kinskel batch INPUTS... -o OUTDIR``: the skeletons of many animations, one result folder each.

The inputs are expanded into a list of animations (:func:`find_inputs`), each given a stable result
folder name (:func:`result_names`); each is extracted as ``kinskel extract`` does (:func:`run_one`) by
the workers of a Dask cluster (:mod:`._cluster`: a local one of ``--jobs`` processes, or the one at
``--scheduler``), or in this process with ``--jobs 1`` or without Dask. A failing input is a row of
the summary table (``OUTDIR/batch.csv``, ``OUTDIR/batch.json``), not the end of the batch.
"""

from __future__ import annotations

import csv
import glob
import hashlib
import io
import json
import os
import signal
import sys
from collections import Counter
from contextlib import closing, contextmanager
from pathlib import Path

from .. import exchange
from .._output import atomic_output_file, check_output_dir, discard_scratch
from .._version import __version__
from ..errors import InputError, KinskelError
from ..exchange.frames import MESH_FORMATS, is_pattern, natural_key
from ..params import ExtractParams
from . import _cluster
from ._common import (Progress, RawDescriptionHelpFormatter, add_param_flags, now, one_line,
                      params_from_args)
from .extract import extract_into

ANIMATION_SUFFIXES = (".npz", ".npy", ".pc2", ".mdd", ".gltf", ".glb", ".abc", ".fbx", ".blend", ".usd", ".usda",
                      ".usdc", ".usdz")
"""Files that hold a whole animation: in a folder, each is one input."""
CACHE_SUFFIXES = (".pc2", ".mdd", ".npy")
"""Point caches: their faces come from --mesh, else from a mesh file of the same name beside them."""
COLUMNS = ("input", "output", "status", "frames", "vertices", "faces", "nodes", "topological", "motion",
           "edges", "warnings", "seconds", "error")
"""The columns of ``batch.csv`` (and the keys of each row of ``batch.json``)."""
TEST_KILL_VARIABLE = "KINSKEL_TEST_KILL_WORKER"
"""For the tests only: comma-separated input names (without extension) whose task kills the process
running it with SIGKILL, as the kernel's out-of-memory killer would."""

EPILOG = """\
inputs:
  FILE         one animation (any format 'kinskel extract' reads)
  FOLDER       a folder of mesh frames (.obj/.ply/.off/.stl, and no animation files) is one
               animation, as for 'kinskel extract'. Any other folder is searched, subfolders
               included: each animation file in it (.npz .npy .pc2 .mdd .gltf .glb .abc .fbx
               .blend) is one input, and each frame folder below it is one input. Mesh files beside
               animation files are not inputs (they are the base meshes of point caches). Hidden
               files and folders, OUTDIR and folders holding a skeleton.json are left out.
  'PATTERN'    a quoted glob pattern (for lists too long for the shell): every file or folder it
               matches is taken as if given by name. ('kinskel extract' reads a pattern as the
               frames of one animation; here, give the folder of the frames.)
  A point cache (.pc2, .mdd, .npy) takes its faces from --mesh, else from the mesh file of the same
  name beside it (walk.pc2 and walk.obj).

results:
  OUTDIR/NAME/ holds what 'kinskel extract -o' writes. NAME is the input's name without its
  extension, under the folder it was found in (OUTDIR mirrors the layout of a searched folder:
  dataset/subject1/walk.npz gives OUTDIR/subject1/walk/). Inputs that would share a name keep their
  extension (walk-npz, walk-glb), then 8 hex digits of a hash of their path. The same inputs always give the
  same names, so a rerun finds its results: an input whose OUTDIR/NAME/skeleton.json exists is
  skipped (whatever parameters made it) unless --overwrite. Each result is written atomically, so an
  interrupted batch leaves no half result.

summary:
  OUTDIR/batch.csv and OUTDIR/batch.json: one row per input (input, output, status done / skipped /
  failed, frames, vertices, faces, node counts, warnings, seconds, error), written atomically at
  the end, also after Ctrl-C (inputs not reached: status 'not run'). A failed input is also
  reported as it happens, in one line on stderr.

where the work runs:
  By default on a local Dask cluster of --jobs worker processes, one input at a time each (their
  numeric libraries get an equal share of the cores); with --jobs 1, or when Dask is not installed
  (pip install 'kinskel[dask]'), in this process, one input at a time. --scheduler ADDRESS (or the
  variable DASK_SCHEDULER_ADDRESS) sends the inputs to the workers of a running Dask cluster
  ('dask scheduler', 'dask worker', dask-jobqueue, ...): each worker reads its input and writes its
  result folder itself, so the inputs and OUTDIR must be on a file system that every worker sees, at
  the same paths. A worker that dies (killed, out of memory) loses only its input, which is run again
  up to --retries times, then fails as a row (on a cluster joined with --scheduler, the scheduler's
  own allowed-failures setting decides: start it with DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=1
  to match --retries 1). No more inputs are sent than the workers have threads, so a dying worker is
  never held against inputs waiting behind the one it was running.

exit status:
  0  every input done or skipped
  1  some inputs failed (the others' results are written)
  2  the batch could not start (no inputs found, OUTDIR not writable, bad option, scheduler not
     reached)
"""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "batch", help="compute the skeletons of many animations, one result folder each",
        description="Compute the kinematic skeleton of every animation among INPUTS, each into its "
                    "own folder of OUTDIR (the files of 'kinskel extract -o'), with a summary table "
                    "OUTDIR/batch.csv. A failing input is reported and the batch goes on; results "
                    "already in OUTDIR are kept, so an interrupted batch resumes where it stopped.",
        epilog=EPILOG, formatter_class=RawDescriptionHelpFormatter)
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="animation files, folders, or quoted glob patterns (see 'inputs' below)")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder of the results")
    p.add_argument("-j", "--jobs", type=int, default=0,
                   help="worker processes of the local Dask cluster, each on one input at a time (0: one "
                        "per CPU core; 1: no cluster, in this process); not used with --scheduler")
    p.add_argument("--scheduler", metavar="ADDRESS", default=os.environ.get("DASK_SCHEDULER_ADDRESS"),
                   help="run on the Dask cluster of this scheduler (tcp://HOST:PORT), whose workers see "
                        "the inputs and OUTDIR at the same paths (default: $DASK_SCHEDULER_ADDRESS)")
    p.add_argument("--retries", type=int, default=1, metavar="N",
                   help="times an input is run again after its worker died (local cluster)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="give up reaching --scheduler after this long")
    p.add_argument("--mesh", help="base mesh that gives the faces of every point cache (.pc2, .mdd)")
    p.add_argument("--fps", type=float, help="sample glTF, Alembic, FBX and .blend animations at this rate "
                                             "(default: their own; see kinskel extract --help)")
    p.add_argument("--animation", help="name or index of the glTF animation to read")
    p.add_argument("--overwrite", action="store_true", help="redo inputs whose result is in OUTDIR")
    p.add_argument("--figures", action="store_true", help="also draw the figures into each result")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar and no summary; failed inputs are still reported on stderr")
    add_param_flags(p)
    p.set_defaults(func=run)


# ------------------------------------------------------------------------------------------ inputs

def find_inputs(arguments, exclude=()) -> list[tuple[Path, Path]]:
    """The animations named by ``arguments`` (files, folders, glob patterns; see ``EPILOG``).

    Returns
    -------
    list of (path, base): ``path`` an animation (a file or a folder of frames), ``base`` the folder
    its result name is taken relative to (the argument's parent, or the searched folder). In the
    order of the arguments, a folder's content in natural order; each animation once. A path that
    does not exist is kept, so that its extraction fails with the reader's message.
    """
    excluded = {Path(p).resolve() for p in exclude}
    found, seen = [], set()

    def add(path: Path, base: Path) -> None:
        key = path.resolve()
        if key not in seen and key not in excluded:
            seen.add(key)
            found.append((path, base))

    for argument in arguments:
        if is_pattern(argument) and not Path(argument).exists():
            matches = sorted(glob.glob(argument), key=natural_key) or [argument]
        else:
            matches = [argument]
        for match in matches:
            path = Path(match.rstrip("/") or "/")
            if path.is_dir() and not _is_frame_folder(path):
                for item in _search(path, excluded):
                    add(item, path)
            else:
                add(path, path.parent)
    return found


def _is_frame_folder(folder: Path) -> bool:
    """Whether ``folder`` is one animation: mesh frames in it, and no animation files."""
    try:
        suffixes = {p.suffix.lower() for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")}
    except OSError:
        return False
    return bool(suffixes & set(MESH_FORMATS)) and not suffixes & set(ANIMATION_SUFFIXES)


def _search(folder: Path, excluded: set) -> list[Path]:
    """The animation files and frame folders in ``folder`` and below, in natural order."""
    try:
        items = sorted(folder.iterdir(), key=lambda p: natural_key(p.name))
    except OSError:
        return [folder]  # unreadable: an input that fails with the reader's message
    found = []
    for item in items:
        if item.name.startswith(".") or item.resolve() in excluded:
            continue
        if item.is_dir():
            if (item / "skeleton.json").exists():
                continue  # a result folder, not an input
            found += [item] if _is_frame_folder(item) else _search(item, excluded)
        elif item.suffix.lower() in ANIMATION_SUFFIXES:
            found.append(item)
    return found


def result_names(inputs: list[tuple[Path, Path]]) -> list[str]:
    """The result folder name (a relative path, '/'-separated) of every ``(path, base)`` of
    :func:`find_inputs`: the path under its base without the extension; names that coincide (case
    aside) keep their extension, then a hash of the resolved path. A function of the inputs alone."""
    def clash(names):
        uses = Counter(n.lower() for n in names)
        return [uses[n.lower()] > 1 for n in names]

    relative = [path.relative_to(base) for path, base in inputs]
    suffixes = ["" if path.is_dir() else r.suffix for r, (path, _) in zip(relative, inputs)]
    names = [r.as_posix()[:len(r.as_posix()) - len(s)] for r, s in zip(relative, suffixes)]
    names = [f"{n}-{s[1:]}" if c and s else n for n, s, c in zip(names, suffixes, clash(names))]
    return [f"{n}-{hashlib.sha1(str(p.resolve()).encode()).hexdigest()[:8]}" if c else n
            for n, (p, _), c in zip(names, inputs, clash(names))]


def load_options(path: Path, mesh: str | None, fps: float | None, animation: str | None) -> dict:
    """The reader options for ``path``: the flags, and for a point cache with no --mesh the mesh file
    of the same name beside it."""
    options = {k: v for k, v in (("mesh", mesh), ("fps", fps), ("animation", animation)) if v}
    if "mesh" not in options and path.suffix.lower() in CACHE_SUFFIXES:
        beside = [path.with_suffix(s) for s in MESH_FORMATS if path.with_suffix(s).is_file()]
        if beside:
            options["mesh"] = str(beside[0])
    return options


# ---------------------------------------------------------------------------------------- one input

def run_one(task: dict) -> dict:
    """Extract one input into its result folder; the row of the summary table (nothing is kept).

    ``task`` holds ``input``, ``output``, ``options`` (reader options), ``params`` (ExtractParams as
    a dict) and ``figures``. Every error is caught: a :class:`~kinskel.errors.KinskelError` gives its
    one-line message, anything else its type and first line (a bug to report, not a bad input).
    """
    start = now()
    if Path(task["input"]).stem in os.environ.get(TEST_KILL_VARIABLE, "").split(","):
        os.kill(os.getpid(), signal.SIGKILL)
    row = {"input": task["input"], "output": task["output"]}
    try:
        animation = exchange.load(task["input"], **task["options"])
        result, _ = extract_into(Path(task["output"]), animation, ExtractParams(**task["params"]),
                                 task["figures"])
    except KinskelError as exc:
        return {**row, "status": "failed", "error": one_line(exc)}
    except Exception as exc:  # noqa: BLE001 - one input's fault must not end the batch
        return {**row, "status": "failed",
                "error": f"internal error (a bug in kinskel): {type(exc).__name__}: {one_line(exc)}"}
    return {**row, "status": "done", **_row_counts(result.input, result.skeleton.counts()),
            "warnings": len(result.warnings), "seconds": round(now() - start, 3)}


def _row_counts(summary: dict, counts: dict) -> dict:
    return {**{k: summary.get(k) for k in ("frames", "vertices", "faces")},
            **{k: counts.get(k) for k in ("nodes", "topological", "motion", "edges")}}


def existing_row(task: dict) -> dict | None:
    """The row of an input whose result is already there (None when there is none)."""
    marker = Path(task["output"]) / "skeleton.json"
    if not marker.exists():
        return None
    try:
        doc = json.loads(marker.read_text())
    except (OSError, ValueError):
        doc = {}
    doc = doc if isinstance(doc, dict) else {}
    return {"input": task["input"], "output": task["output"], "status": "skipped",
            **_row_counts(doc.get("input") or {}, doc.get("counts") or {}),
            "warnings": len(doc.get("warnings") or [])}


# -------------------------------------------------------------------------------------------- batch

def run(args) -> int:
    params = params_from_args(args)
    for flag, value in (("--jobs", args.jobs), ("--retries", args.retries)):
        if value < 0:
            raise InputError(f"{flag} {value}: must be 0 or more")
    if not args.connect_timeout > 0:
        raise InputError(f"--connect-timeout {args.connect_timeout}: must be > 0 seconds")
    outdir = check_output_dir(args.output, overwrite=True)  # writable; results are checked one by one
    inputs = find_inputs(args.inputs, exclude=[outdir])
    if not inputs:
        raise InputError(f"{' '.join(args.inputs)}: no animations found (see 'kinskel batch --help')")
    tasks = [{"input": str(path), "output": str(outdir / name), "params": params.to_dict(),
              "options": load_options(path, args.mesh, args.fps, args.animation), "figures": args.figures}
             for (path, _), name in zip(inputs, result_names(inputs))]
    rows = {} if args.overwrite else {t["output"]: row for t in tasks if (row := existing_row(t))}
    todo = [task for task in tasks if task["output"] not in rows]

    progress = Progress(args.quiet)
    table: list[dict] = []
    try:
        with engine(args, len(todo), progress) as (where, workers, results_of):
            start = now()
            try:
                with progress.task("batch", total=len(tasks)) as step:
                    record = _recorder(rows, outdir, step)
                    for row in list(rows.values()):
                        record(row)
                    with closing(results_of(todo)) as results:
                        for row in results:
                            record(row)
            finally:  # also after Ctrl-C: the table says what was done
                table = [rows.get(task["output"]) or {"input": task["input"], "output": task["output"],
                                                      "status": "not run"} for task in tasks]
                seconds = now() - start
                write_tables(outdir, table, params, workers, seconds, where)
    finally:
        # A writer killed mid-result leaves a hidden scratch folder. On a cluster joined with
        # --scheduler an input cancelled by Ctrl-C may still be running: its scratch is left to it.
        for row in table:
            if row["status"] in ("done", "failed") or not args.scheduler:
                discard_scratch(row["output"])
    for line in summary_lines(table, outdir, where, seconds):
        progress.say(line)
    return 1 if any(row["status"] == "failed" for row in table) else 0


def _recorder(rows: dict, outdir: Path, step):
    """``record(row)``: keep the row, report a failure on stderr in one line, advance the bar."""
    def record(row: dict) -> None:
        rows[row["output"]] = row
        if row["status"] == "failed":
            error = row["error"]
            where = "" if row["input"] in error else f"{row['input']}: "
            print(f"kinskel: error: {where}{error}", file=sys.stderr)
        step(Path(row["output"]).relative_to(outdir).as_posix())
    return record


@contextmanager
def engine(args, count: int, progress: Progress):
    """Where ``count`` tasks run: yield ``(where, workers, results_of)``, ``results_of(tasks)`` yielding
    the row of each task as it finishes. A Dask cluster (the one at ``--scheduler``, else a local one
    of ``--jobs`` workers when there are two inputs or more), or this process."""
    jobs = min(args.jobs or os.cpu_count() or 1, max(count, 1))
    if count and (args.scheduler or jobs > 1):
        if not _cluster.dask_missing():
            with _cluster.connect(args.scheduler, jobs, args.retries, args.connect_timeout) as cluster:
                progress.say(f"batch: {count} inputs to run on {cluster.description}"
                             + (f", dashboard {cluster.dashboard}" if cluster.dashboard else ""))
                for line in _cluster.notes(cluster, args.retries):
                    progress.say(line)
                yield (cluster.description, cluster.workers,
                       lambda tasks: _cluster.run_on_cluster(cluster.client, tasks, run_one))
            return
        if args.scheduler:
            raise InputError(f"--scheduler {args.scheduler}: Dask is not installed "
                             f"({_cluster.INSTALL_HINT})")
        progress.say(f"batch: Dask is not installed ({_cluster.INSTALL_HINT}): the inputs run in this "
                     "process, one at a time")
    yield "this process", 1, lambda tasks: (run_one(task) for task in tasks)


def write_tables(outdir: Path, table: list[dict], params, workers: int, seconds: float,
                 where: str) -> None:
    """``batch.csv`` (one row per input, :data:`COLUMNS`) and ``batch.json`` (the same rows, with the
    parameters, where they ran and on how many workers, and the total time), each written atomically."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(table)
    doc = {"format": "kinskel-batch", "kinskel_version": __version__, "parameters": params.to_dict(),
           "ran_on": where, "workers": workers, "seconds": round(seconds, 3), "counts": status_counts(table),
           "inputs": [{key: row.get(key) for key in COLUMNS} for row in table]}
    with atomic_output_file(outdir / "batch.csv") as path:
        path.write_text(text.getvalue())
    with atomic_output_file(outdir / "batch.json") as path:
        path.write_text(json.dumps(doc, indent=1) + "\n")


def status_counts(table: list[dict]) -> dict:
    statuses = [row["status"] for row in table]
    return {status: statuses.count(status) for status in ("done", "skipped", "failed", "not run")}


def summary_lines(table: list[dict], outdir: Path, where: str, seconds: float) -> list[str]:
    counts = status_counts(table)
    done = [row["seconds"] for row in table if row["status"] == "done"]
    lines = [f"batch: {len(table)} inputs: {counts['done']} done, {counts['skipped']} skipped, "
             f"{counts['failed']} failed; {seconds:.1f} s on {where}"
             + (f", {sum(done) / len(done):.2f} s per input extracted" if done else "")]
    if counts["skipped"]:
        lines.append(f"skipped {counts['skipped']} input{'s' * (counts['skipped'] > 1)} whose result was "
                     f"already in {outdir} "
                     "(kept as they were; --overwrite redoes them)")
    if counts["failed"]:
        lines.append(f"failed: {counts['failed']} input{'s' * (counts['failed'] > 1)}, the errors are in "
                     f"{outdir}/batch.csv")
    lines.append(f"wrote {outdir}/: {counts['done']} result folders, batch.csv, batch.json")
    return lines
