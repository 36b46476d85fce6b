"""The tube finder on dark beads against a dark backdrop.

Black beads (sRGB 46, shaded 23-48) touching the tube's edge against a backdrop of 32 are
as dark as the backdrop; only their texture tells them from it, and that texture is a
fraction of the white beads'. The tube must be found whole all the same.
"""
import numpy as np
import pytest

from rockrotate.tube import find_tube

BOX = (50, 40, 950, 260)           # tube interior x0, y0, x1, y1 [px]


def _beads(dark_rows: slice | None = None, dark_cols: slice | None = None, seed: int = 0):
    """Shaded discs (radius 10 px) on a lattice filling the box, black where the box's rows /
    columns fall in the given tube-frame ranges, white elsewhere; voids 30, backdrop 32."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = BOX
    img = np.full((300, 1000, 3), 32.0)
    img[y0:y1, x0:x1] = 30.0
    r = 10.0
    for cy in np.arange(y0 + r, y1 - r + 1, 2 * r * 0.9):
        for cx in np.arange(x0 + r, x1 - r + 1, 2 * r * 0.95):
            cx2, cy2 = cx + rng.uniform(-1, 1), cy + rng.uniform(-1, 1)
            top, left = int(cy2 - r - 1), int(cx2 - r - 1)
            yy, xx = np.mgrid[top:top + int(2 * r) + 3, left:left + int(2 * r) + 3]
            nx, ny = (xx + 0.5 - cx2) / r, (yy + 0.5 - cy2) / r
            disc = nx * nx + ny * ny < 1.0
            nz = np.sqrt(np.clip(1.0 - nx * nx - ny * ny, 0.0, 1.0))
            # light from the upper left: ambient 0.5 + diffuse 0.55 cos
            cos = np.clip(-0.2 * nx - 0.3 * ny + 0.93 * nz, 0.0, 1.0)
            dark = ((dark_rows is None or dark_rows.start <= cy - y0 < dark_rows.stop)
                    and (dark_cols is None or dark_cols.start <= cx - x0 < dark_cols.stop))
            albedo = 46.0 if dark else 235.0
            patch = img[top:top + disc.shape[0], left:left + disc.shape[1]]
            patch[disc] = (albedo * (0.5 + 0.55 * cos))[disc, None]
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("dark_rows, dark_cols", [
    (slice(120, 999), None),          # black beads at the bottom
    (None, slice(0, 360)),            # black beads at the left end
    (slice(0, 100), slice(500, 999)),  # black beads in the top right corner
])
def test_black_beads_at_the_edge_against_a_dark_backdrop(dark_rows, dark_cols):
    image = _beads(dark_rows, dark_cols)
    tube = find_tube(image)
    corners = tube.corners_xy
    x0, y0, x1, y1 = BOX
    # the discs start at the box's edges (up to 1 px of jitter, and a void column at the far
    # end of the lattice): within 4 px of the box, never outside it by more than 1 px
    assert abs(tube.angle_deg) < 0.3
    assert x0 - 1 <= corners[:, 0].min() <= x0 + 4 and x1 - 16 <= corners[:, 0].max() <= x1 + 1
    assert y0 - 1 <= corners[:, 1].min() <= y0 + 4 and y1 - 8 <= corners[:, 1].max() <= y1 + 1
