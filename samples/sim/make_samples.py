"""Writes the `ingest sim` sample stores, byte for byte the same on every run.

    python samples/sim/make_samples.py OUT_DIR

Each store has the exact upstream layout at a tiny size (few frames, few points, small images):

- adroit_door_expert.zarr: DP3 (3D Diffusion Policy) Adroit door, as its generator writes it: data/img
  (N, H, W, 3) uint8, data/state (N, 24) float32, data/point_cloud (N, P, 3) float32, data/depth (N, H, W)
  float32, data/action (N, 28) float32, meta/episode_ends (E,) int64; Blosc(zstd, clevel 3, byte
  shuffle); chunks of C rows with every other axis whole.
- dexart_laptop_expert.zarr: DP3 DexArt laptop: state (N, 32), action (N, 22), point_cloud (N, P, 6) xyz +
  rgb in 0..1, img.
- bidexhands_handover.zarr: a 3D ManiFlow Bi-DexHands HandOver store (action (N, 40), state (N, 48),
  point_cloud (N, P, 3)), compressed with Blosc(lz4, clevel 5, bit shuffle), as diffusion-policy replay
  buffers allow.
- door-human-v2/: a Minari dataset directory (data/main_data.hdf5 with groups episode_K holding
  observations (T + 1, 39) float64, actions (T, 28) float32, rewards, terminations, truncations and
  infos/success (T + 1,) bool; data/metadata.json), two of four episodes successful.
- hammer-expert-v1.hdf5: a D4RL file (flat observations (N, 46), actions (N, 26), rewards, terminals,
  timeouts, infos/goal_achieved), two of three episodes successful.

Values are smooth, seeded signals; hand joint states follow the commanded targets with a lag so that they
stay within the joint limits.
"""

import json
import os
import shutil
import sys

import h5py
import numcodecs
import numpy as np
import zarr

# Actuator control ranges (the presets' ranges) of the Adroit hand (24) and door arm (4).
ADROIT_HAND = [(-0.52, 0.17), (-0.79, 0.61), (-0.44, 0.44), (0, 1.6), (0, 1.6), (0, 1.6),
               (-0.44, 0.44), (0, 1.6), (0, 1.6), (0, 1.6), (-0.44, 0.44), (0, 1.6), (0, 1.6), (0, 1.6),
               (0, 0.7), (-0.44, 0.44), (0, 1.6), (0, 1.6), (0, 1.6), (-1, 1), (0, 1.3), (-0.26, 0.26),
               (-0.52, 0.52), (-1.571, 0)]
# Joint limits of the same 24 joints (the codebook's), which states respect.
ADROIT_HAND_LIMITS = [(-0.524, 0.175), (-0.785, 0.611), (-0.436, 0.436), (0, 1.571), (0, 1.571),
                      (0, 1.571), (-0.436, 0.436), (0, 1.571), (0, 1.571), (0, 1.571), (-0.436, 0.436),
                      (0, 1.571), (0, 1.571), (0, 1.571), (0, 0.698), (-0.436, 0.436), (0, 1.571),
                      (0, 1.571), (0, 1.571), (-1.047, 1.047), (0, 1.309), (-0.262, 0.262),
                      (-0.524, 0.524), (-1.571, 0)]
ALLEGRO_LIMITS = [(-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618)] * 3 + [
    (0.263, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719)]


def smooth_actions(rng, frames, width, amplitude=0.8):
    """Normalized commands in [-1, 1]: a few sines per column with random phases."""
    t = np.arange(frames)[:, None]
    freq = rng.uniform(0.02, 0.08, size=(1, width))
    phase = rng.uniform(0, 2 * np.pi, size=(1, width))
    return (amplitude * np.sin(2 * np.pi * freq * t + phase)).astype(np.float32)


def lagged_positions(actions, ranges, limits):
    """Joint positions that follow the commanded targets (mapped through `ranges`) one frame late."""
    lo = np.array([r[0] for r in ranges])
    hi = np.array([r[1] for r in ranges])
    targets = lo + (np.clip(actions, -1, 1) + 1) / 2 * (hi - lo)
    pos = np.vstack([targets[:1], targets[:-1]])
    llo = np.array([r[0] for r in limits])
    lhi = np.array([r[1] for r in limits])
    return np.clip(pos, llo, lhi).astype(np.float32)


def table_cloud(rng, frames, points, colours):
    """A table patch and an object moving over it, (frames, points, 3 or 6)."""
    base = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.02], size=(points, 3))
    obj = rng.normal(0, 0.03, size=(points // 4, 3))
    out = []
    for k in range(frames):
        centre = np.array([0.1 * np.cos(k / 10), 0.1 * np.sin(k / 10), 0.1 + 0.002 * k])
        frame = base.copy()
        frame[: points // 4] = obj + centre
        out.append(frame)
    xyz = np.stack(out).astype(np.float32)
    if not colours:
        return xyz
    rgb = np.broadcast_to(rng.uniform(0, 1, size=(1, points, 3)), (frames, points, 3))
    return np.concatenate([xyz, rgb.astype(np.float32)], axis=2)


def write_zarr(path, arrays, episode_ends, chunk_rows, compressor):
    """A zarr v2 directory store in the DP3 layout: data/* arrays and meta/episode_ends."""
    root = zarr.group(zarr.DirectoryStore(path), overwrite=True)
    data = root.create_group("data")
    meta = root.create_group("meta")
    for name, arr in arrays.items():
        data.create_dataset(name, data=arr, chunks=(chunk_rows,) + arr.shape[1:], dtype=arr.dtype,
                            overwrite=True, compressor=compressor)
    meta.create_dataset("episode_ends", data=np.array(episode_ends, dtype=np.int64), dtype="int64",
                        overwrite=True, compressor=compressor)


def adroit_door(out):
    rng = np.random.default_rng(11)
    lengths = [40, 33, 47]
    action = np.vstack([smooth_actions(rng, n, 28) for n in lengths])
    state = lagged_positions(action[:, 4:], ADROIT_HAND, ADROIT_HAND_LIMITS)
    n = len(action)
    cloud = table_cloud(rng, n, 64, colours=False)
    img = np.broadcast_to((np.arange(n)[:, None, None, None] * 2 + np.arange(8)[None, :, None, None] * 16)
                          % 256, (n, 8, 8, 3)).astype(np.uint8)
    depth = (0.5 + 0.01 * np.arange(n)[:, None, None] + np.zeros((1, 8, 8))).astype(np.float32)
    compressor = numcodecs.Blosc(cname="zstd", clevel=3, shuffle=1)
    write_zarr(os.path.join(out, "adroit_door_expert.zarr"),
               {"img": img, "state": state, "point_cloud": cloud, "depth": depth, "action": action},
               np.cumsum(lengths), 32, compressor)


def dexart_laptop(out):
    rng = np.random.default_rng(12)
    lengths = [30, 26]
    action = np.vstack([smooth_actions(rng, n, 22) for n in lengths])
    hand = lagged_positions(action[:, 6:], ALLEGRO_LIMITS, ALLEGRO_LIMITS)
    n = len(action)
    arm = (0.2 * np.sin(np.arange(n)[:, None] / 15 + np.arange(6)[None, :])).astype(np.float32)
    extra = rng.normal(0, 0.05, size=(n, 10)).astype(np.float32)
    state = np.hstack([arm, hand, extra]).astype(np.float32)
    cloud = table_cloud(rng, n, 48, colours=True)
    img = np.zeros((n, 8, 8, 3), dtype=np.uint8)
    img[:, :4] = 200
    compressor = numcodecs.Blosc(cname="zstd", clevel=3, shuffle=1)
    write_zarr(os.path.join(out, "dexart_laptop_expert.zarr"),
               {"state": state, "action": action, "point_cloud": cloud, "img": img},
               np.cumsum(lengths), 20, compressor)


def bidexhands_handover(out):
    rng = np.random.default_rng(13)
    lengths = [25, 31]
    action = np.vstack([smooth_actions(rng, n, 40) for n in lengths])
    n = len(action)
    state = rng.normal(0, 0.1, size=(n, 48)).astype(np.float32)
    cloud = table_cloud(rng, n, 32, colours=False)
    compressor = numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.BITSHUFFLE)
    write_zarr(os.path.join(out, "bidexhands_handover.zarr"),
               {"action": action, "state": state, "point_cloud": cloud},
               np.cumsum(lengths), 16, compressor)


def h5_dataset(group, name, data):
    group.create_dataset(name, data=data, track_times=False)


def door_minari(out):
    rng = np.random.default_rng(14)
    root = os.path.join(out, "door-human-v2")
    os.makedirs(os.path.join(root, "data"))
    lengths = [20, 25, 18, 22]
    successful = [True, False, True, False]
    path = os.path.join(root, "data", "main_data.hdf5")
    with h5py.File(path, "w", libver="earliest", track_order=False) as f:
        for k, (n, ok) in enumerate(zip(lengths, successful)):
            g = f.create_group(f"episode_{k}")
            g.attrs["id"] = k
            g.attrs["total_steps"] = n
            actions = smooth_actions(rng, n, 28)
            hand = lagged_positions(actions[:, 4:], ADROIT_HAND, ADROIT_HAND_LIMITS)
            arm = (0.3 * np.sin(np.arange(n)[:, None] / 8 + np.arange(3)[None, :])).astype(np.float32)
            features = rng.normal(0, 0.1, size=(n, 12))
            obs = np.hstack([arm, hand, features]).astype(np.float64)
            obs = np.vstack([obs, obs[-1:]])  # Minari keeps the final observation: T + 1 rows
            h5_dataset(g, "observations", obs)
            h5_dataset(g, "actions", actions)
            h5_dataset(g, "rewards", np.linspace(-1.0, 10.0 if ok else -0.5, n))
            h5_dataset(g, "terminations", np.zeros(n, dtype=bool))
            trunc = np.zeros(n, dtype=bool)
            trunc[-1] = True
            h5_dataset(g, "truncations", trunc)
            infos = g.create_group("infos")
            success = np.zeros(n + 1, dtype=bool)
            if ok:
                success[n // 2:] = True
            h5_dataset(infos, "success", success)
    metadata = {"dataset_id": "D4RL/door/human-v2", "total_episodes": len(lengths),
                "total_steps": int(sum(lengths)), "env_name": "AdroitHandDoor-v1",
                "minari_version": "0.5.0", "data_format": "hdf5"}
    with open(os.path.join(root, "data", "metadata.json"), "w") as fh:
        json.dump(metadata, fh, indent=2, sort_keys=True)
        fh.write("\n")


def hammer_d4rl(out):
    rng = np.random.default_rng(15)
    lengths = [15, 20, 12]
    successful = [True, True, False]
    obs, act, rew, term, tout, goal = [], [], [], [], [], []
    for n, ok in zip(lengths, successful):
        a = smooth_actions(rng, n, 26)
        hand = lagged_positions(a[:, 2:], ADROIT_HAND, ADROIT_HAND_LIMITS)
        arm = (0.2 * np.sin(np.arange(n)[:, None] / 6 + np.arange(2)[None, :])).astype(np.float32)
        obs.append(np.hstack([arm, hand, rng.normal(0, 0.1, size=(n, 20))]).astype(np.float32))
        act.append(a)
        rew.append(np.linspace(0, 5 if ok else 0.1, n).astype(np.float32))
        term.append(np.zeros(n, dtype=bool))
        t = np.zeros(n, dtype=bool)
        t[-1] = True
        tout.append(t)
        g = np.zeros(n, dtype=bool)
        if ok:
            g[-3:] = True
        goal.append(g)
    with h5py.File(os.path.join(out, "hammer-expert-v1.hdf5"), "w", libver="earliest") as f:
        h5_dataset(f, "observations", np.vstack(obs))
        h5_dataset(f, "actions", np.vstack(act))
        h5_dataset(f, "rewards", np.concatenate(rew))
        h5_dataset(f, "terminals", np.concatenate(term))
        h5_dataset(f, "timeouts", np.concatenate(tout))
        infos = f.create_group("infos")
        h5_dataset(infos, "goal_achieved", np.concatenate(goal))


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    for name in ["adroit_door_expert.zarr", "dexart_laptop_expert.zarr", "bidexhands_handover.zarr",
                 "door-human-v2", "hammer-expert-v1.hdf5"]:
        p = os.path.join(out, name)
        if os.path.isdir(p):
            shutil.rmtree(p)
        elif os.path.exists(p):
            os.remove(p)
    adroit_door(out)
    dexart_laptop(out)
    bidexhands_handover(out)
    door_minari(out)
    hammer_d4rl(out)


if __name__ == "__main__":
    main()
