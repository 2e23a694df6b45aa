"""What a learned planner sees: the orbital image, a goal channel and, for ``-coord`` variants, goal-relative coordinates.

Never the cost grid: the networks must plan from the image alone, as in the
paper (grid maps: the image *is* the obstacle map; Mars maps: gray + edges).

Channel layout at pixel resolution (H = h * cell_px, W = w * cell_px):

* ``image`` channels, as stored in ``Terrain.image``;
* one goal channel: 1 on the goal cell's ``cell_px x cell_px`` pixels, 0 elsewhere
  (the paper's "target image");
* with ``coords``: (goal_row - row) / S, (goal_col - col) / S and their
  Euclidean norm / S, in planning cells measured from each pixel's centre,
  with the fixed scale ``S = COORD_SCALE`` so that one set of weights means
  the same thing on every map size (CoordConv, made goal-relative).
"""

from __future__ import annotations

import numpy as np

#: Bumped whenever the meaning of an input channel changes; weights record it.
INPUT_VERSION = 1
#: Cells per unit of the coordinate channels.
COORD_SCALE = 32.0
COORD_CHANNELS = 3


def input_channels(image_channels: int, coords: bool) -> int:
    """Number of channels a network gets for ``image_channels`` image channels."""
    return image_channels + 1 + (COORD_CHANNELS if coords else 0)


def batch_inputs(images: np.ndarray, goals: np.ndarray, cell_px: int, coords: bool) -> np.ndarray:
    """(B, C_in, H, W) float32 network inputs for B images (B, C, H, W) and goal cells (B, 2)."""
    images = np.asarray(images, dtype=np.float32)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    if images.ndim != 4 or len(images) != len(goals):
        raise ValueError(f"need images (B, C, H, W) and goals (B, 2); got {images.shape} and {goals.shape}")
    b, c, height, width = images.shape
    if height % cell_px or width % cell_px:
        raise ValueError(f"an image of {height}x{width} px does not split into cells of {cell_px} px")
    out = np.zeros((b, input_channels(c, coords), height, width), dtype=np.float32)
    out[:, :c] = images
    for i, (gr, gc) in enumerate(goals):
        out[i, c, gr * cell_px : (gr + 1) * cell_px, gc * cell_px : (gc + 1) * cell_px] = 1.0
    if coords:
        rows = (np.arange(height, dtype=np.float32) + 0.5) / cell_px
        cols = (np.arange(width, dtype=np.float32) + 0.5) / cell_px
        d_row = ((goals[:, 0, None].astype(np.float32) + 0.5) - rows[None]) / COORD_SCALE  # (B, H)
        d_col = ((goals[:, 1, None].astype(np.float32) + 0.5) - cols[None]) / COORD_SCALE  # (B, W)
        out[:, c + 1] = d_row[:, :, None]
        out[:, c + 2] = d_col[:, None, :]
        out[:, c + 3] = np.hypot(d_row[:, :, None], d_col[:, None, :])
    return out


def terrain_input(image: np.ndarray, cell_px: int, goal: tuple[int, int], coords: bool) -> np.ndarray:
    """(1, C_in, H, W) input for one map image (C, H, W) and one goal."""
    return batch_inputs(np.asarray(image)[None], np.asarray([goal]), cell_px, coords)
