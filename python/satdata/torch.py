"""A PyTorch ``IterableDataset`` over ``satdata.Loader``; torch is imported only when the dataset is built.

Use it with ``torch.utils.data.DataLoader(ds, batch_size=None, num_workers=K)``: the loader already yields
batches. Each torch worker gets its own part of the rank's share (``worker_split``), so K workers and
``world_size`` ranks split every epoch into ``world_size * K`` disjoint, equal-length parts. Exact resume is a
property of ``satdata.Loader`` itself (its ``state_dict``); with torch workers, resume by epoch.
"""

from __future__ import annotations

from typing import Any, Dict, Tuple

__all__ = ["SatdataIterableDataset", "worker_split", "to_tensors"]


def worker_split(worker_info: Any) -> Tuple[int, int]:
    """(worker, num_workers) from ``torch.utils.data.get_worker_info()`` (None in the main process)."""
    if worker_info is None:
        return 0, 1
    worker, num = int(worker_info.id), int(worker_info.num_workers)
    if num < 1 or not 0 <= worker < num:
        raise ValueError(f"worker {worker} of {num}: expected 0 <= worker < num_workers")
    return worker, num


def _torch():
    try:
        import torch  # noqa: PLC0415
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "satdata.torch needs PyTorch: pip install torch (satdata.Loader itself needs only NumPy)"
        ) from e
    return torch


def to_tensors(batch: Dict[str, Any]) -> Dict[str, Any]:
    """The batch with its NumPy arrays wrapped as torch tensors (``torch.from_numpy``: no copy)."""
    torch = _torch()
    return {k: torch.from_numpy(v) if hasattr(v, "__array_interface__") else v for k, v in batch.items()}


def _build_class():
    torch = _torch()

    class SatdataIterableDataset(torch.utils.data.IterableDataset):
        """Batches of ``satdata.Loader(*args, **kwargs)`` as dicts of tensors, split by torch worker."""

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__()
            for key in ("worker", "num_workers"):
                if key in kwargs:
                    raise ValueError(f"`{key}` is set from the torch worker info")
            self._args, self._kwargs = args, kwargs
            self._epoch = 0

        def set_epoch(self, epoch: int) -> None:
            """The epoch the next iteration serves (call before each epoch, as with DistributedSampler)."""
            self._epoch = int(epoch)

        def __iter__(self):
            from . import Loader  # noqa: PLC0415

            worker, num = worker_split(torch.utils.data.get_worker_info())
            loader = Loader(*self._args, worker=worker, num_workers=num, **self._kwargs)
            loader.set_epoch(self._epoch)
            for batch in loader:
                yield to_tensors(batch)

    return SatdataIterableDataset


_cache: Dict[str, Any] = {}


def __getattr__(name: str) -> Any:
    if name == "SatdataIterableDataset":
        if name not in _cache:
            _cache[name] = _build_class()
        return _cache[name]
    raise AttributeError(f"module 'satdata.torch' has no attribute {name!r}")


