"""The fast sensor paths (issue 21) against the straightforward ones they replace, bit for bit.

The occupancy grid is computed per (row, box) as a bit mask of columns; ``_grid_by_cells`` (the
per-cell comparisons, still used for grids wider than 32 cells) is the reference it must match
exactly, also where cell centres lie exactly on a box edge (axis-aligned boxes and headings).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpark import sensors

LOT = jnp.asarray([20.0, 20.0], jnp.float32)


def _scenes(seed, n, n_boxes, aligned):
    rng = np.random.default_rng(seed)
    boxes = np.concatenate([rng.uniform(1, 19, (n, n_boxes, 2)), rng.uniform(-math.pi, math.pi, (n, n_boxes, 1)),
                            rng.uniform(0.3, 4.5, (n, n_boxes, 1)), rng.uniform(0.3, 2.0, (n, n_boxes, 1))], axis=-1)
    poses = np.c_[rng.uniform(0.5, 19.5, (n, 2)), rng.uniform(-math.pi, math.pi, n)]
    if aligned:  # edges and cell centres on the same half-metre lattice: ties everywhere
        boxes[..., :2] = np.round(boxes[..., :2] * 2) / 2
        boxes[..., 3:] = np.round(boxes[..., 3:] * 2) / 2 + 0.5
        boxes[..., 2] = rng.integers(-2, 3, (n, n_boxes)) * (math.pi / 2)
        poses[:, :2] = np.round(poses[:, :2] * 2) / 2
        poses[:, 2] = rng.integers(-2, 3, n) * (math.pi / 2)
    mask = rng.uniform(size=(n, n_boxes)) < 0.8
    f = lambda a: jnp.asarray(a, jnp.float32)
    return f(poses), f(boxes), jnp.asarray(mask)


def _both(grid_size, cell):
    def run(fn):
        def one(pose, boxes, mask):
            coef = sensors._boxes_in_sensor_frame(pose[0], pose[1], pose[2], boxes)
            return fn(pose[0], pose[1], pose[2], coef, mask, LOT, grid_size, jnp.float32(cell))
        return jax.jit(jax.vmap(one))
    return run(sensors._grid), run(sensors._grid_by_cells)


@pytest.mark.parametrize("grid_size,cell", [(16, 1.0), (1, 1.0), (7, 0.37), (32, 0.5), (20, 1.3), (16, 0.5)])
@pytest.mark.parametrize("aligned", [False, True])
def test_grid_bit_masks_match_the_cell_by_cell_grid(grid_size, cell, aligned):
    fast, slow = _both(grid_size, cell)
    for seed, n_boxes in [(0, 22), (1, 1), (2, 12)]:
        poses, boxes, mask = _scenes(seed + 10 * aligned, 500, n_boxes, aligned)
        a, b = np.asarray(fast(poses, boxes, mask)), np.asarray(slow(poses, boxes, mask))
        assert a.shape == (500, grid_size, grid_size)
        np.testing.assert_array_equal(a, b)
        assert 0 < a.mean() < 1 or grid_size == 1
