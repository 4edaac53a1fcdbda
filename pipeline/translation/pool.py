"""The CycleGAN image pool (Shrivastava et al. 2017; ``util/image_pool.py``, docs/reference/model.md §4).

The discriminators see a history of generated images instead of only the latest ones: while the pool
fills, each new image is stored and returned; once full, with probability 1/2 the new image replaces a
random stored one and the stored one is returned, otherwise the new image is returned.
"""

from __future__ import annotations

import numpy as np
import torch

SWAP_PROBABILITY = 0.5


class ImagePool:
    def __init__(self, size: int, rng: np.random.Generator | None = None) -> None:
        self.size = size
        self.images: list[torch.Tensor] = []
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def query(self, images: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) new fakes -> (B, C, H, W) fakes for the discriminator (detached)."""
        if self.size == 0:
            return images.detach()
        out = []
        for image in images.detach():
            if len(self.images) < self.size:
                self.images.append(image.clone())
                out.append(image)
            elif self.rng.random() > SWAP_PROBABILITY:
                i = int(self.rng.integers(self.size))
                out.append(self.images[i].clone())
                self.images[i] = image.clone()
            else:
                out.append(image)
        return torch.stack(out)

    def state(self) -> list[torch.Tensor]:
        return [t.clone() for t in self.images]

    def load(self, images: list[torch.Tensor]) -> None:
        if len(images) > self.size:
            raise ValueError(f"image pool: {len(images)} stored images exceed its size {self.size}")
        self.images = [t.clone() for t in images]
