"""satdata.Loader against pyarrow's reading of the same rows; resume; rank partition; bad inputs; the
import-free parts of satdata.torch."""

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import satdata

ROOT = Path(__file__).resolve().parents[2]


def satdata_bin() -> str:
    """The satdata CLI (SATDATA_BIN, else the workspace's debug build)."""
    env = os.environ.get("SATDATA_BIN")
    candidates = [env] if env else []
    target = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
    candidates += [os.path.join(target, p, "satdata") for p in ("debug", "fast", "release")]
    for c in candidates:
        if c and os.path.exists(c):
            return c
    pytest.fail("no satdata binary: build it (cargo build) or set SATDATA_BIN")


def ingest(out: Path, embodiments: str, episodes: int, seconds: float, seed: int = 0, horizon: int = 8) -> Path:
    subprocess.run(
        [satdata_bin(), "ingest", "synthetic", "-e", embodiments, "--episodes", str(episodes),
         "--seconds", str(seconds), "--seed", str(seed), "--cloud-points", "256", "-T", str(horizon),
         "--max-pad", str(horizon - 1), "-N", "64", "--row-group-rows", "16", "--out", str(out), "--quiet"],
        check=True, capture_output=True,
    )
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return ingest(tmp_path_factory.mktemp("ds") / "mixed", "xhand_right,inspire_right,sat_rig", 2, 2.0)


def pyarrow_rows(ds: Path):
    """Every stored row, read with pyarrow only, keyed by sample_id."""
    manifest = json.loads((ds / "manifest.json").read_text())
    T_o, N = manifest["params"]["obs_horizon"], manifest["params"]["points"]
    rows = {}
    for shard in manifest["shards"]:
        t = pq.read_table(ds / shard["file"])
        cols = t.to_pydict()
        pts = t["points"].combine_chunks()
        for i, sid in enumerate(cols["sample_id"]):
            p = cols["points"][i]
            rows[sid] = {
                "actions": np.array(cols["actions"][i], dtype=np.float32),  # (D, T)
                "state": np.array(cols["state"][i], dtype=np.float32),
                "ids": np.stack([cols["joint_embodiment"][i], cols["joint_function"][i], cols["joint_rotation"][i]], axis=1),
                "joint_index": np.array(cols["joint_index"][i]),
                "action_mask": np.array(cols["action_mask"][i], dtype=bool),
                "points": None if p is None else np.frombuffer(p, dtype="<f4").reshape(T_o, N, 3),
                "point_counts": cols["point_counts"][i],
                "instruction": cols["instruction"][i],
                "embodiment": cols["embodiment_id"][i],
                "domain": {"human": 0, "robot": 1, "sim": 2}[cols["domain"][i]],
            }
        del pts
    return rows


def test_batches_equal_what_pyarrow_reads(dataset):
    rows = pyarrow_rows(dataset)
    M = 16
    loader = satdata.Loader(dataset, batch_size=24, seed=3, points=M, window_rows=40)
    seen = []
    for b in loader:
        B, D, T = b["actions"].shape
        assert b["actions"].dtype == np.float32 and b["token_mask"].dtype == np.bool_
        assert b["ids"].shape == (B, D, 3) and b["ids"].dtype == np.int64
        assert b["points"].shape == (B, 2, M, 3) and b["point_counts"].shape == (B, 2)
        assert b["actions"].flags["C_CONTIGUOUS"] and b["actions"].flags["WRITEABLE"]
        for i, sid in enumerate(b["sample_id"].tolist()):
            r = rows[sid]
            d = r["actions"].shape[0]
            assert np.array_equal(b["actions"][i, :d], r["actions"])
            assert not b["actions"][i, d:].any() and not b["token_mask"][i, d:].any()
            assert b["token_mask"][i, :d].all()
            assert np.array_equal(b["state"][i, :d], r["state"])
            assert np.array_equal(b["ids"][i, :d], r["ids"])
            assert np.array_equal(b["joint_index"][i, :d], r["joint_index"])
            assert np.array_equal(b["action_mask"][i], r["action_mask"])
            if r["points"] is not None:
                assert np.array_equal(b["points"][i], r["points"][:, :M])
                assert b["point_counts"][i].tolist() == [min(c, M) for c in r["point_counts"]]
            else:
                assert not b["points"][i].any() and not b["point_counts"][i].any()
            assert b["instruction"][i] == r["instruction"]
            want = -1 if r["instruction"] is None else int.from_bytes(
                hashlib.sha256(r["instruction"].encode()).digest()[:8], "big") >> 1
            assert b["instruction_id"][i] == want == (satdata.instruction_id(r["instruction"]) if r["instruction"] else -1)
            assert b["embodiment"][i] == r["embodiment"] and b["domain"][i] == r["domain"]
            seen.append(sid)
    assert sorted(seen) == sorted(rows), "one epoch is every row once"
    assert seen != sorted(seen), "shuffled"


def test_normalization_matches_numpy_quantiles(dataset, tmp_path):
    rows = pyarrow_rows(dataset)
    # Statistics with NumPy (linear quantiles, numpy's default, as schemas/normalization-v1.md says).
    per = {}
    for r in rows.values():
        valid = r["action_mask"]
        for k, j in enumerate(r["joint_index"].tolist()):
            e = per.setdefault((r["embodiment"], j), {"position": [], "action": []})
            e["position"].append(r["state"][k])
            e["action"].extend(r["actions"][k][valid].tolist())

    def block(v):
        v = np.asarray(v, dtype=np.float64)
        return {"count": len(v), "min": v.min(), "max": v.max(), "mean": v.mean(), "std": v.std(ddof=1),
                "q01": np.quantile(v, 0.01), "q50": np.quantile(v, 0.5), "q99": np.quantile(v, 0.99)}

    emb = {}
    for (e, j), v in sorted(per.items()):
        emb.setdefault(e, []).append({"index": j, "name": f"j{j}", "lower": -1, "upper": 1,
                                      "position": block(v["position"]), "action": block(v["action"])})
    doc = {"format": "satdata-normalization", "version": 1, "quantiles": "exact", "datasets": [str(dataset)],
           "embodiments": [{"id": e, "name": f"e{e}", "joints": j} for e, j in emb.items()]}
    path = tmp_path / "norm.json"
    path.write_text(json.dumps(doc, default=float))
    raw = satdata.Loader(dataset, batch_size=32, seed=1)
    norm = satdata.Loader(dataset, batch_size=32, seed=1, normalize=True, normalization=path)
    for r, n in zip(raw, norm):
        assert np.array_equal(r["sample_id"], n["sample_id"])
        for i in range(len(r["sample_id"])):
            e = int(r["embodiment"][i])
            for k in np.flatnonzero(r["token_mask"][i]):
                j = int(r["joint_index"][i, k])
                b = block(per[(e, j)]["action"])
                want = 2 * (r["actions"][i, k].astype(np.float64) - b["q01"]) / (b["q99"] - b["q01"]) - 1
                np.testing.assert_allclose(n["actions"][i, k], want, rtol=1e-5, atol=1e-5)
        actions, state = norm.denormalize(n)
        np.testing.assert_allclose(actions, r["actions"], rtol=5e-7, atol=1e-7)
        np.testing.assert_allclose(state, r["state"], rtol=5e-7, atol=1e-7)


def test_resume_is_exact(dataset):
    a = satdata.Loader(dataset, batch_size=10, seed=5, window_rows=40)
    for _ in range(3):
        a.next_batch()
    state = json.loads(json.dumps(a.state_dict()))
    expect = [a.next_batch() for _ in range(len(a) + 2)]
    b = satdata.Loader(dataset, batch_size=10, seed=5, window_rows=40)
    b.load_state_dict(state)
    got = [b.next_batch() for _ in range(len(b) + 2)]
    assert len(got) == len(expect)
    for x, y in zip(got, expect):
        assert (x is None) == (y is None)
        if x is not None:
            for k in x:
                if isinstance(x[k], np.ndarray):
                    assert x[k].tobytes() == y[k].tobytes(), k
                else:
                    assert x[k] == y[k]
    with pytest.raises(ValueError, match="fingerprint"):
        satdata.Loader(dataset, batch_size=10, seed=6).load_state_dict(state)


def test_ranks_split_an_epoch(dataset):
    total = satdata.Loader(dataset).epoch_len
    parts = []
    for rank in range(3):
        ids = [s for b in satdata.Loader(dataset, batch_size=7, rank=rank, world_size=3) for s in b["sample_id"].tolist()]
        parts.append(ids)
    assert len({len(p) for p in parts}) == 1
    flat = [s for p in parts for s in p]
    assert len(set(flat)) == len(flat) == total // 3 * 3


def test_bad_inputs_raise_clear_python_exceptions(dataset, tmp_path):
    with pytest.raises(satdata.SatdataError, match="no manifest"):
        satdata.Loader(tmp_path / "missing")
    with pytest.raises(ValueError, match="rank"):
        satdata.Loader(dataset, rank=3, world_size=2)
    with pytest.raises(ValueError, match="points"):
        satdata.Loader(dataset, points=1000)
    # Another format version.
    v2 = tmp_path / "v2"
    shutil.copytree(dataset, v2)
    m = json.loads((v2 / "manifest.json").read_text())
    m["format_version"] = 2
    (v2 / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(satdata.SatdataError, match="format version 2"):
        satdata.Loader(v2)
    # A corrupt shard: named, with the reason; skipped on request and counted.
    bad = tmp_path / "bad"
    shutil.copytree(dataset, bad)
    shard = bad / json.loads((bad / "manifest.json").read_text())["shards"][0]["file"]
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(satdata.BadShardError, match=r"shard-00000\.parquet.*SHA-256"):
        satdata.Loader(bad)
    # (The dataset has one shard: all of it is bad, so mix it with a good one.)
    with pytest.raises(satdata.SatdataError, match="no samples"):
        satdata.Loader(bad, skip_bad_shards=True)
    loader = satdata.Loader([bad, dataset], skip_bad_shards=True)
    assert [b["path"].endswith("shard-00000.parquet") for b in loader.stats()["bad_shards"]] == [True]
    assert loader.epoch_len == satdata.Loader(dataset).epoch_len
    assert all((b["dataset"] == 1).all() for b in loader)
    # Incompatible datasets (another T) name both.
    other = ingest(tmp_path / "t4", "xhand_right", 1, 1.0, horizon=4)
    with pytest.raises(satdata.IncompatibleDatasetsError, match="horizon T"):
        satdata.Loader([dataset, other])


def test_torch_module_without_torch():
    # Torch is not installed in CI: only the import-free parts are tested here.
    code = ("import sys, satdata.torch as st; assert 'torch' not in sys.modules; "
            "print(st.worker_split(None))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "(0, 1)"

    class Info:
        id, num_workers = 2, 4

    import satdata.torch as st

    assert st.worker_split(Info()) == (2, 4)
    Info.id = 4
    with pytest.raises(ValueError):
        st.worker_split(Info())
    try:
        import torch  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pip install torch"):
            _ = st.SatdataIterableDataset
