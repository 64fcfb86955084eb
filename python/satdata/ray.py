"""Run ``satdata ingest`` and ``satdata stats`` on a Ray cluster: one Ray task per part, then a merge.

    python -m satdata.ray ingest SOURCE ARGS... --parts N --out DATASET
    python -m satdata.ray stats DATASET... --parts N [STATS ARGS...]

``ingest``: every task runs ``satdata ingest SOURCE ARGS... --part I/N --out PARTS/part-I`` (the same
flags as a whole ingest), Ray retries a task that fails (``--max-retries``, Ray's own ``max_retries``),
and the driver then runs ``satdata merge`` into DATASET: the same shards and manifest, byte for byte, as
``satdata ingest SOURCE ARGS... --out DATASET`` on one machine. ``stats``: every task runs
``satdata stats DATASET... --part I/N --partial-out PARTS/stats-I.bin`` (the value pass over a slice of
the row groups), and the driver runs ``satdata stats DATASET... --from-partials ...``: the same statistics
as one ``satdata stats``.

Paths must be on storage that every node sees (a shared or mounted file system; the directory of
partial datasets defaults to ``DATASET.parts`` beside DATASET). The satdata binary is ``--satdata``, else
``$SATDATA_BIN``, else ``satdata`` on ``PATH``, on every node. Progress goes to stderr as tasks finish;
``--json`` prints the merge summary on stdout.

Driver options (all others are passed to satdata): ``--parts N`` (required), ``--out DATASET``
(ingest), ``--work DIR``, ``--satdata BIN``, ``--address ADDR`` (an existing cluster; default: start a
local one), ``--num-cpus K`` (for a local cluster), ``--cpus-per-task C`` (also the task's
``RAYON_NUM_THREADS``), ``--max-retries R`` (default 3), ``--keep-parts``, ``--overwrite``, ``--json``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

__all__ = ["DriverOptions", "find_binary", "ingest", "main", "parse_args", "stats"]


@dataclass
class DriverOptions:
    """What the driver itself needs; everything in ``args`` goes to satdata unchanged."""

    command: str
    parts: int
    args: List[str]
    out: Optional[Path] = None
    work: Optional[Path] = None
    satdata: Optional[str] = None
    address: Optional[str] = None
    num_cpus: Optional[int] = None
    cpus_per_task: float = 1.0
    max_retries: int = 3
    keep_parts: bool = False
    overwrite: bool = False
    json: bool = False
    ray_init: Dict[str, Any] = field(default_factory=dict)


_VALUE_OPTIONS = {
    "--parts": "parts",
    "--out": "out",
    "-o": "out",
    "--work": "work",
    "--satdata": "satdata",
    "--address": "address",
    "--num-cpus": "num_cpus",
    "--cpus-per-task": "cpus_per_task",
    "--max-retries": "max_retries",
}
_FLAG_OPTIONS = {"--keep-parts": "keep_parts", "--overwrite": "overwrite", "--json": "json"}


def parse_args(argv: Sequence[str]) -> DriverOptions:
    """Splits ``argv`` (``ingest ...`` or ``stats ...``) into driver options and satdata arguments."""
    if not argv or argv[0] not in ("ingest", "stats"):
        raise SystemExit(__doc__)
    values: Dict[str, Any] = {}
    rest: List[str] = []
    i = 1
    while i < len(argv):
        a = argv[i]
        name, eq, inline = a.partition("=")
        if name in _VALUE_OPTIONS:
            if eq:
                value = inline
            elif i + 1 < len(argv):
                i += 1
                value = argv[i]
            else:
                raise SystemExit(f"satdata.ray: {name} needs a value")
            values[_VALUE_OPTIONS[name]] = value
        elif a in _FLAG_OPTIONS:
            values[_FLAG_OPTIONS[a]] = True
        else:
            rest.append(a)
        i += 1
    if "parts" not in values:
        raise SystemExit("satdata.ray: pass --parts N, the number of Ray tasks")
    try:
        opts = DriverOptions(
            command=argv[0],
            parts=int(values["parts"]),
            args=rest,
            out=Path(values["out"]) if "out" in values else None,
            work=Path(values["work"]) if "work" in values else None,
            satdata=values.get("satdata"),
            address=values.get("address"),
            num_cpus=int(values["num_cpus"]) if "num_cpus" in values else None,
            cpus_per_task=float(values.get("cpus_per_task", 1.0)),
            max_retries=int(values.get("max_retries", 3)),
            keep_parts=bool(values.get("keep_parts", False)),
            overwrite=bool(values.get("overwrite", False)),
            json=bool(values.get("json", False)),
        )
    except ValueError as e:
        raise SystemExit(f"satdata.ray: {e}") from None
    if opts.parts < 1:
        raise SystemExit("satdata.ray: --parts must be at least 1")
    if opts.command == "ingest" and opts.out is None:
        raise SystemExit("satdata.ray: ingest needs --out DATASET")
    return opts


def find_binary(given: Optional[str] = None) -> str:
    """The satdata binary: ``given``, else ``$SATDATA_BIN``, else ``satdata`` on ``PATH``."""
    for candidate in (given, os.environ.get("SATDATA_BIN")):
        if candidate:
            if not (os.path.isfile(candidate) and os.access(candidate, os.X_OK)):
                raise FileNotFoundError(f"satdata.ray: {candidate} is not an executable file")
            return os.path.abspath(candidate)
    found = shutil.which("satdata")
    if not found:
        raise FileNotFoundError(
            "satdata.ray: no satdata binary: pass --satdata BIN, set SATDATA_BIN, or put satdata on PATH"
        )
    return found


class SatdataFailed(RuntimeError):
    """A satdata command exited with an error (Ray retries the task that raised it)."""


def _run(cmd: List[str], env: Optional[Dict[str, str]] = None, cwd: Optional[str] = None) -> str:
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    if done.returncode != 0:
        raise SatdataFailed(
            f"{' '.join(cmd)} exited {done.returncode}:\n{done.stderr.strip()[-4000:]}"
        )
    return done.stdout


def _task_env(cpus: float) -> Dict[str, str]:
    env = dict(os.environ)
    env["RAYON_NUM_THREADS"] = str(max(1, int(cpus)))
    return env


def _ingest_part(binary: str, args: List[str], index: int, count: int, out: str, cpus: float, cwd: str) -> dict:
    """One Ray task: converts part ``index`` of ``count`` into the partial dataset ``out``."""
    # --overwrite: a retried task finds what the failed try left (shards without a manifest).
    cmd = [binary, "--json", "ingest", *args, "--out", out, "--part", f"{index}/{count}", "--overwrite"]
    started = time.perf_counter()
    # In the driver's directory, so that inputs given as relative paths (which the manifest records as
    # given) name the same files.
    summary = json.loads(_run(cmd, _task_env(cpus), cwd))
    summary["part"] = index
    summary["task_seconds"] = time.perf_counter() - started
    return summary


def _stats_part(
    binary: str, datasets: List[str], rest: List[str], index: int, count: int, out: str, cpus: float, cwd: str
) -> dict:
    """One Ray task: the value pass of part ``index`` of ``count`` into the file ``out``."""
    cmd = [binary, "--json", "stats", *datasets, *rest, "--part", f"{index}/{count}", "--partial-out", out]
    started = time.perf_counter()
    summary = json.loads(_run(cmd, _task_env(cpus), cwd))
    summary["part"] = index
    summary["task_seconds"] = time.perf_counter() - started
    return summary


def _log(text: str, opts: DriverOptions) -> None:
    print(f"satdata.ray: {text}", file=sys.stderr, flush=True)


def _run_tasks(
    opts: DriverOptions,
    remote_fn: Callable[..., Any],
    calls: List[tuple],
    describe: Callable[[dict], str],
) -> tuple:
    """Submits one task per part and reports each as it finishes; returns the results in part order and
    the seconds from submitting the first task to the end of the last (Ray's start-up not included)."""
    import ray

    started_here = False
    if not ray.is_initialized():
        init = dict(opts.ray_init)
        if opts.address:
            init["address"] = opts.address
        elif opts.num_cpus is not None:
            init["num_cpus"] = opts.num_cpus
        ray.init(**init)
        started_here = True
    try:
        # Ship this module's code with the task, so that the nodes need Ray and the satdata binary only.
        if __name__ != "__main__":  # functions of __main__ travel by value anyway
            ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
        task = ray.remote(max_retries=opts.max_retries, retry_exceptions=True, num_cpus=opts.cpus_per_task)(
            remote_fn
        )
        started = time.perf_counter()
        pending = {task.remote(*c): k for k, c in enumerate(calls)}
        results: List[Optional[dict]] = [None] * len(calls)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                k = pending.pop(ref)
                results[k] = ray.get(ref)
                finished = len(calls) - len(pending)
                _log(
                    f"part {k}/{len(calls)} done ({finished} of {len(calls)}, "
                    f"{time.perf_counter() - started:.1f} s): {describe(results[k])}",
                    opts,
                )
        return [r for r in results if r is not None], time.perf_counter() - started
    finally:
        if started_here:
            ray.shutdown()


def ingest(opts: DriverOptions) -> dict:
    """Converts the parts on Ray, merges them into ``opts.out`` and returns the merge summary."""
    binary = find_binary(opts.satdata)
    assert opts.out is not None
    out = opts.out.resolve()
    work = (opts.work or out.with_name(out.name + ".parts")).resolve()
    work.mkdir(parents=True, exist_ok=True)
    args = [a for a in opts.args]
    plan = json.loads(_run([binary, "--json", "plan", *args, "--out", str(out), "--parts", str(opts.parts)]))
    sizes = ", ".join(f"{len(p['units'])}" for p in plan["parts"])
    _log(f"{len(plan['units'])} units in {opts.parts} parts (units per part: {sizes}); parts in {work}", opts)
    outs = [str(work / f"part-{i:05d}") for i in range(opts.parts)]
    results, tasks_seconds = _run_tasks(
        opts,
        _ingest_part,
        [(binary, args, i, opts.parts, outs[i], opts.cpus_per_task, os.getcwd()) for i in range(opts.parts)],
        lambda r: f"{r['episodes']} episodes, {r['samples']} samples, {r['frames']} frames in {r['task_seconds']:.1f} s",
    )
    merge_cmd = [binary, "--json", "merge", *outs, "--out", str(out)]
    if opts.overwrite:
        merge_cmd.append("--overwrite")
    merge_started = time.perf_counter()
    summary = json.loads(_run(merge_cmd))
    merge_seconds = time.perf_counter() - merge_started
    _log(
        f"merged into {out}: {summary['episodes']} episodes, {summary['samples']} samples, "
        f"{summary['shards']} shard(s) in {merge_seconds:.1f} s",
        opts,
    )
    if not opts.keep_parts:
        for o in outs:
            shutil.rmtree(o, ignore_errors=True)
        try:
            work.rmdir()
        except OSError:
            pass
    summary["parts_seconds"] = tasks_seconds
    summary["merge_seconds"] = merge_seconds
    summary["frames"] = sum(r["frames"] for r in results)
    return summary


def stats(opts: DriverOptions) -> str:
    """Runs the value pass of ``satdata stats`` on Ray in parts, then the statistics from the parts;
    returns what ``satdata stats`` prints."""
    binary = find_binary(opts.satdata)
    datasets = [a for a in opts.args if not a.startswith("-") and Path(a, "manifest.json").is_file()]
    if not datasets:
        raise SystemExit("satdata.ray: stats needs at least one DATASET directory (with a manifest.json)")
    rest = [a for a in opts.args if a not in datasets]
    work = (opts.work or Path(datasets[0]).resolve().with_name(Path(datasets[0]).name + ".stats-parts")).resolve()
    work.mkdir(parents=True, exist_ok=True)
    files = [str(work / f"stats-{i:05d}.bin") for i in range(opts.parts)]
    _ = _run_tasks(
        opts,
        _stats_part,
        [
            (binary, datasets, _pass_options(rest), i, opts.parts, files[i], opts.cpus_per_task, os.getcwd())
            for i in range(opts.parts)
        ],
        lambda r: f"{r['row_groups']} row groups, {r['samples']} samples in {r['task_seconds']:.1f} s",
    )
    cmd = [binary, *(["--json"] if opts.json else []), "stats", *datasets, *rest, "--from-partials", *files]
    printed = _run(cmd)
    if not opts.keep_parts:
        for f in files:
            Path(f).unlink(missing_ok=True)
        try:
            work.rmdir()
        except OSError:
            pass
    return printed


def _pass_options(rest: List[str]) -> List[str]:
    """The options of ``satdata stats`` that the value pass needs (the others only shape the report)."""
    return [a for a in rest if a == "--allow-missing"]


def main(argv: Optional[Sequence[str]] = None) -> int:
    """The command line: ``python -m satdata.ray ingest|stats ...``."""
    opts = parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        if opts.command == "ingest":
            summary = ingest(opts)
            if opts.json:
                print(json.dumps(summary, indent=2))
            else:
                print(
                    f"wrote {summary['dataset']}: {summary['episodes']} episodes, {summary['samples']} samples "
                    f"in {summary['shards']} shard(s) from {summary['parts']} parts; parts {summary['parts_seconds']:.1f} s, "
                    f"merge {summary['merge_seconds']:.1f} s"
                )
            return 0 if summary["episodes"] > 0 else 1
        print(stats(opts), end="")
        return 0
    except (SatdataFailed, FileNotFoundError) as e:
        print(str(e), file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
