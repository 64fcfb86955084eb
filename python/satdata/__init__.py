"""satdata: stream satdata structural-action datasets into shuffled, mixed, padded NumPy batches.

The work is done by the Rust loader of ``satdata-trainer`` (``satdata._native``); this module gives it a
Pythonic face. See ``Loader`` for the batch fields, and ``satdata.torch`` for a PyTorch ``IterableDataset``.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

from . import _native
from ._native import BadShardError, IncompatibleDatasetsError, SatdataError, instruction_id

__all__ = [
    "Loader",
    "SatdataError",
    "BadShardError",
    "IncompatibleDatasetsError",
    "instruction_id",
]

PathLike = Union[str, "os.PathLike[str]"]


class Loader:
    """A deterministic, resumable stream of padded batches from one or more satdata datasets.

    Each batch is a dict of NumPy arrays (B = batch size, D = the batch's largest D_a, T = horizon,
    T_o = observation frames, M = points per frame):

    - ``actions`` float32 [B, D, T]: joint trajectories (normalized when ``normalize=True``);
    - ``token_mask`` bool [B, D]: real joint tokens (the rest is zero padding);
    - ``ids`` int64 [B, D, 3]: the codebook triplet (e, f, r) of each token;
    - ``joint_index`` int64 [B, D]: each token's joint index in its embodiment;
    - ``action_mask`` bool [B, T]: real steps (false past the end of an episode);
    - ``state`` float32 [B, D]: joint positions at the anchor frame (normalized when ``normalize=True``);
    - ``points`` float32 [B, T_o, M, 3]: the first M points of each stored frame (an FPS subsample);
    - ``colors`` uint8 [B, T_o, M, 3]: only with ``colors=True``;
    - ``point_counts`` int32 [B, T_o]: real points per frame (<= M; 0 = no cloud);
    - ``instruction`` list of str or None; ``instruction_id`` int64 [B] (stable SHA-256 prefix, -1 = none);
    - ``embodiment`` int64 [B], ``domain`` uint8 [B] (0 human, 1 robot, 2 sim), ``sample_id`` int64 [B],
      ``dataset`` int64 [B] (index into ``datasets``).

    The arrays take over the Rust buffers: no copy is made after assembly.

    Args:
        datasets: a dataset directory, a mixture file (``.json``), or a list of them.
        batch_size: samples per batch.
        seed: seed of every shuffle and mixture draw; (seed, epoch) fixes the order.
        rank, world_size: this process's share of each epoch (equal-length, disjoint parts).
        weights: per-dataset weights (a list), or a dict of per-domain (``human``/``robot``/``sim``) or
            per-embodiment weights. None: by size (``temperature`` 1 = one exact pass per epoch).
        points: M <= N points kept per frame (default N).
        normalize: map actions and states to [-1, 1] with ``stats/normalization.json``.
        normalize_mode: ``quantile`` (q01/q99, default), ``min_max`` or ``mean_std``.
        normalization: a normalization file for all datasets (default: the mixture's, else each dataset's).
        temperature: p proportional to n^(1/temperature) when no weights are given.
        epoch_samples: samples per epoch over all ranks (default: all samples).
        window_rows: samples per in-memory shuffle window (memory and shuffle quality).
        prefetch: windows decoded ahead.
        threads: decoding threads (0 = one per core).
        colors: also return ``colors``.
        remainder: ``drop`` (default) or ``pad`` the samples that do not split evenly between parts.
        drop_last: leave out a last, short batch.
        skip_bad_shards: leave out bad shards and row groups (see ``stats()``) instead of raising.
        verify_checksums: check every shard's SHA-256 against the manifest at open (default True).
        worker, num_workers: a further split inside the rank (``satdata.torch`` sets them).

    Raises:
        SatdataError: a missing dataset or manifest, another format version, unreadable files.
        BadShardError: a corrupt, truncated or mismatching shard (without ``skip_bad_shards``).
        IncompatibleDatasetsError: datasets with different T, T_o, N or codebooks.
        ValueError: an option out of range, or a state from other datasets or options.
    """

    def __init__(
        self,
        datasets: Union[PathLike, Sequence[PathLike]],
        batch_size: int = 256,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
        weights: Optional[Union[Sequence[float], Mapping[str, float]]] = None,
        points: Optional[int] = None,
        normalize: bool = False,
        *,
        normalize_mode: str = "quantile",
        normalization: Optional[PathLike] = None,
        temperature: float = 1.0,
        epoch_samples: Optional[int] = None,
        window_rows: int = 4096,
        prefetch: int = 2,
        threads: int = 0,
        colors: bool = False,
        remainder: str = "drop",
        drop_last: bool = False,
        skip_bad_shards: bool = False,
        verify_checksums: bool = True,
        worker: int = 0,
        num_workers: int = 1,
    ) -> None:
        if isinstance(datasets, (str, os.PathLike)):
            datasets = [datasets]
        paths = [os.fspath(d) for d in datasets]
        if isinstance(weights, Mapping):
            weights = {str(k): float(v) for k, v in weights.items()}
        elif weights is not None:
            weights = [float(w) for w in weights]
        self._native = _native.NativeLoader(
            paths,
            int(batch_size),
            int(seed),
            int(rank),
            int(world_size),
            weights,
            None if points is None else int(points),
            bool(normalize),
            normalize_mode,
            None if normalization is None else os.fspath(normalization),
            float(temperature),
            None if epoch_samples is None else int(epoch_samples),
            int(window_rows),
            int(prefetch),
            int(threads),
            bool(colors),
            remainder,
            bool(drop_last),
            bool(skip_bad_shards),
            bool(verify_checksums),
            int(worker),
            int(num_workers),
        )

    def __iter__(self) -> Iterator[Dict[str, Any]]:
        """Batches of the current epoch; iterating again serves the next epoch."""
        while True:
            batch = self._native.next_batch()
            if batch is None:
                return
            yield batch

    def __len__(self) -> int:
        """Batches this rank serves per epoch."""
        return int(self._native.batches_per_epoch())

    def next_batch(self) -> Optional[Dict[str, Any]]:
        """The next batch, or None at the end of the epoch (the call after that starts the next one)."""
        return self._native.next_batch()

    def state_dict(self) -> Dict[str, Any]:
        """The position in the stream (epoch, what is left of it, samples consumed): JSON-serializable."""
        return json.loads(self._native.state_json())

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Continues from ``state_dict()``: byte-identical batches with the same world size; with another,
        the rest of the epoch is split anew (nothing repeated or skipped)."""
        self._native.load_state_json(json.dumps(dict(state)))

    def set_epoch(self, epoch: int) -> None:
        """Jumps to the start of ``epoch``."""
        self._native.set_epoch(int(epoch))

    @property
    def epoch(self) -> int:
        """The current epoch."""
        return int(self._native.epoch())

    @property
    def epoch_len(self) -> int:
        """Samples per epoch over all ranks."""
        return int(self._native.epoch_len())

    @property
    def shape(self) -> Tuple[int, int, int]:
        """(T, T_o, N) of the datasets."""
        return tuple(self._native.shape())  # type: ignore[return-value]

    def streams(self) -> List[Tuple[str, int, float]]:
        """The mixture's streams: (name, samples, target probability)."""
        return list(self._native.streams())

    def stats(self) -> Dict[str, Any]:
        """Samples and batches served, bad shards and row groups left out, samples skipped."""
        return json.loads(self._native.stats_json())

    def denormalize(self, batch: Mapping[str, Any]) -> Tuple[Any, Any]:
        """The inverse of normalization: (actions, state) in joint units for a (possibly predicted) batch
        with ``actions``, ``state``, ``token_mask``, ``joint_index``, ``embodiment`` and ``dataset``."""
        return self._native.denormalize(dict(batch))
