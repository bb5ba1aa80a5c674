"""Maps shared by the core tests."""

import numpy as np

from dgn_ros.core.occupancy import OccupancyGrid


def corridor_grid() -> OccupancyGrid:
    """A mapped 6 m x 2 m corridor along x (-3..3 m), walled at y = -1 and 1 and open at both
    ends onto unknown space: a frontier at each end."""
    grid = OccupancyGrid(0.1, (-4.0, -2.0), (40, 80))
    xs, ys = np.meshgrid(np.arange(-2.95, 2.95, 0.05), np.arange(-0.95, 0.95, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    sides = np.array([(x, y) for x in np.arange(-2.95, 2.95, 0.05) for y in (-1.0, 1.0)])
    for _ in range(5):
        grid.mark_obstacles(sides)
    return grid
