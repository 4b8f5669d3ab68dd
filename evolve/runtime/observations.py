"""What a policy sees of an observation: `clip((obs - mean) / std)`, or the observation itself."""

import numpy as np


def normalized(obs: np.ndarray, mean: np.ndarray, std: np.ndarray, clip: float) -> np.ndarray:
    """`(obs - mean) / std` in the dtype of `mean` and `std`, clipped to +-`clip` (0: not), float32."""
    z = (obs.astype(mean.dtype, copy=False) - mean) / std
    if clip > 0:
        np.clip(z, -clip, clip, out=z)
    return z.astype(np.float32, copy=False)
