"""The Ray driver on a real local Ray cluster: 4 parts of an ingest, one killed mid-way and retried by Ray,
merged into exactly the bytes of a single-machine ingest; statistics from 4 partial passes equal to one
`satdata stats`; plan estimates against the zarr store as zarr-python reads it.

Needs the satdata binary built with the `stats` feature: SATDATA_BIN (tests/run_all.sh sets it). Without
it the tests fail under CI and are skipped otherwise."""

import json
import os
import stat
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("SATDATA_BIN", "")

ray = pytest.importorskip("ray") if not os.environ.get("CI") else __import__("ray")

from satdata import ray as driver  # noqa: E402  (the namespace-package module, PYTHONPATH=python)


def _binary() -> str:
    if not BIN or not os.access(BIN, os.X_OK):
        if os.environ.get("CI"):
            pytest.fail("SATDATA_BIN must name the satdata binary (built with --features stats) under CI")
        pytest.skip("SATDATA_BIN is not set to a satdata binary")
    return BIN


def _satdata(*args: str) -> str:
    done = subprocess.run([_binary(), *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout


def _tree(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


SYNTHETIC = [
    "synthetic", "-e", "xhand_right,allegro_right", "--episodes", "4", "--seconds", "2",
    "-T", "8", "-N", "128", "--row-group-rows", "32",
]


@pytest.fixture(scope="module")
def cluster():
    _binary()
    # A small local cluster: 2 CPUs, a small object store (the tasks pass only JSON summaries).
    ray.init(num_cpus=2, object_store_memory=80 * 1024 * 1024, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _kill_once_wrapper(tmp: Path, part: str) -> Path:
    """A satdata that, the first time it is asked for `part`, is killed mid-way (SIGKILL) and fails."""
    marker = tmp / "killed-once"
    script = tmp / "satdata-kill-once"
    script.write_text(
        "#!/usr/bin/env bash\n"
        f'if [[ " $* " == *" --part {part} "* ]] && [ ! -e "{marker}" ]; then\n'
        f'  touch "{marker}"\n'
        f'  "{_binary()}" "$@" & pid=$!\n'
        "  sleep 0.15; kill -9 $pid 2>/dev/null; wait $pid; exit 137\n"
        "fi\n"
        f'exec "{_binary()}" "$@"\n'
    )
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script


def test_ingest_in_four_ray_tasks_with_one_killed_equals_the_single_machine_ingest(cluster, tmp_path):
    whole = tmp_path / "whole"
    _satdata("--quiet", "ingest", *SYNTHETIC, "--out", str(whole))
    wrapper = _kill_once_wrapper(tmp_path, "1/4")
    merged = tmp_path / "merged"
    opts = driver.parse_args(["ingest", *SYNTHETIC, "--parts", "4", "--out", str(merged), "--satdata", str(wrapper)])
    summary = driver.ingest(opts)
    assert (tmp_path / "killed-once").exists(), "part 1 was killed once and retried by Ray"
    assert summary["parts"] == 4 and summary["episodes"] == 8
    a, b = _tree(whole), _tree(merged)
    assert sorted(a) == sorted(b)
    for name in a:
        assert a[name] == b[name], f"{name} differs"
    assert not (tmp_path / "merged.parts").exists(), "partial datasets removed after the merge"

    # An independent reader: pyarrow sees ids 0..n-1 in order and the manifest's row count.
    import pyarrow.parquet as pq

    manifest = json.loads((merged / "manifest.json").read_text())
    ids = []
    for s in manifest["shards"]:
        ids.extend(pq.read_table(merged / s["file"], columns=["sample_id"])["sample_id"].to_pylist())
    assert ids == list(range(manifest["totals"]["samples"]))


def test_npy_inputs_given_relative_to_the_driver_merge_to_the_single_machine_ingest(cluster, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the manifest records inputs as given: "samples/npy"
    args = ["npy", "samples/npy", "-N", "64", "--row-group-rows", "16"]
    whole, merged = tmp_path / "whole", tmp_path / "merged"
    _satdata("--quiet", "ingest", *args, "--out", str(whole))
    driver.ingest(driver.parse_args(["ingest", *args, "--parts", "3", "--out", str(merged), "--satdata", _binary()]))
    assert _tree(whole) == _tree(merged)
    assert json.loads((merged / "manifest.json").read_text())["sources"][0]["inputs"] == ["samples/npy"]


def test_a_task_that_always_fails_fails_the_run_after_the_retries(cluster, tmp_path):
    bad = tmp_path / "satdata-always-fails"
    bad.write_text(
        "#!/usr/bin/env bash\n"
        'if [[ " $* " == *" --part 2/3 "* ]]; then echo boom >&2; exit 3; fi\n'
        f'exec "{_binary()}" "$@"\n'
    )
    bad.chmod(0o755)
    opts = driver.parse_args(
        ["ingest", *SYNTHETIC, "--parts", "3", "--out", str(tmp_path / "x"), "--satdata", str(bad), "--max-retries", "1"]
    )
    with pytest.raises(driver.SatdataFailed, match="boom"):
        driver.ingest(opts)
    assert not (tmp_path / "x" / "manifest.json").exists()


def test_stats_from_four_ray_tasks_equal_one_satdata_stats(cluster, tmp_path):
    ds = tmp_path / "ds"
    _satdata("--quiet", "ingest", *SYNTHETIC[:-2], "--row-group-rows", "8", "--out", str(ds))
    single = json.loads(_satdata("--json", "stats", str(ds), "--by", "embodiment"))
    opts = driver.parse_args(["stats", str(ds), "--by", "embodiment", "--parts", "4", "--json", "--satdata", _binary()])
    merged = json.loads(driver.stats(opts))
    for key in ("stats", "codebook_frequency"):
        assert merged[key] == single[key], key
    assert single["stats"]["rows"] > 0


def test_plan_estimates_are_the_episode_lengths_zarr_reads(tmp_path):
    import numpy as np
    import zarr

    store = ROOT / "samples" / "sim" / "adroit_door_expert.zarr"
    ends = np.asarray(zarr.open(str(store), mode="r")["meta/episode_ends"][:])
    lengths = np.diff(np.concatenate([[0], ends])).tolist()
    plan = json.loads(_satdata("--json", "plan", "sim", str(store), "--out", str(tmp_path / "o"), "--parts", "2"))
    assert [u["estimate"] for u in plan["units"]] == lengths
    assert all(u["kind"] == "frames" for u in plan["units"])
    assert sum(p["estimate"] for p in plan["parts"]) == int(ends[-1])


def test_driver_options_are_split_from_satdata_arguments():
    o = driver.parse_args(["ingest", "npy", "in/", "-N", "64", "--parts=3", "--out", "d", "--overwrite", "--max-retries", "5"])
    assert (o.parts, o.out, o.overwrite, o.max_retries) == (3, Path("d"), True, 5)
    assert o.args == ["npy", "in/", "-N", "64"]
    with pytest.raises(SystemExit):
        driver.parse_args(["ingest", "npy", "in/", "--out", "d"])
