import os
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, os.PathLike[str]]

class SatdataError(Exception): ...
class BadShardError(SatdataError): ...
class IncompatibleDatasetsError(SatdataError): ...

def instruction_id(text: str) -> int: ...

Batch = Dict[str, Any]
"""actions f32[B,D,T], token_mask bool[B,D], ids i64[B,D,3], joint_index i64[B,D], action_mask bool[B,T],
state f32[B,D], points f32[B,T_o,M,3], colors u8[B,T_o,M,3] (optional), point_counts i32[B,T_o],
instruction list[str|None], instruction_id i64[B], embodiment i64[B], domain u8[B], sample_id i64[B],
dataset i64[B]."""

class Loader:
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
    ) -> None: ...
    def __iter__(self) -> Iterator[Batch]: ...
    def __len__(self) -> int: ...
    def next_batch(self) -> Optional[Batch]: ...
    def state_dict(self) -> Dict[str, Any]: ...
    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...
    def set_epoch(self, epoch: int) -> None: ...
    @property
    def epoch(self) -> int: ...
    @property
    def epoch_len(self) -> int: ...
    @property
    def shape(self) -> Tuple[int, int, int]: ...
    def streams(self) -> List[Tuple[str, int, float]]: ...
    def stats(self) -> Dict[str, Any]: ...
    def denormalize(
        self, batch: Mapping[str, Any]
    ) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]: ...
