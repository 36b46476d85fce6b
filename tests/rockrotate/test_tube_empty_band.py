"""The tube finder where the bed stops well short of the top wall (a half-full tube).

A photograph of a tube rung run (``twin experiment --fidelity tube``) shows the bed, above it
an empty band of the tube's void, then the tube wall seen edge-on as a bright rim. The rim's
outer edge is textured on the coarse pass (a sharp step from the backdrop), so the coarse
region can reach it across the band; the interior is the rim's INNER edge, whatever the
band's height, or the grid's cells would not be the tube's.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rockrotate.io.images import read_image
from rockrotate.tube import find_tube
from twin.packing import wall_layer
from twin.render import Camera, render

LENGTH, SIDE = 0.05, 0.018          # a 5 cm tube of side 1.8 cm [m]
RADII = (1.5e-3, 2.5e-3)            # 3 / 5 mm beads [m]
PX_PER_MM = 5.0


@pytest.mark.parametrize("seed", [7, 8])
@pytest.mark.parametrize("band", [0.25, 0.4, 0.55])
def test_top_is_the_rims_inner_edge_above_an_empty_band(band, seed):
    """Beads only below ``band`` of the side from the top: 22-50 px of empty void between
    the bed and the rim, against the usual reach of 24 px (session 7's finder took the bed's
    surface at 0.4, seed 8, and the rim's outer edge at 0.55). Every side within 0.5 px of
    the interior's true edges (the finder's accuracy on a full tube)."""
    rng = np.random.default_rng(seed)
    pos, rad, species = wall_layer(LENGTH, SIDE, RADII, (0.5, 0.5), rng=rng)
    below = pos[:, 2] - rad < (0.5 - band) * SIDE      # the z = +side/2 wall is the top
    camera = Camera(px_per_mm=PX_PER_MM)
    photo = render(pos[below], rad[below], species[below], length=LENGTH, side=SIDE,
                   facing_wall=-1, camera=camera, seed=1)
    m = camera.margin_px
    truth_y = (m, m + SIDE * 1e3 * PX_PER_MM)
    truth_x = (m, m + LENGTH * 1e3 * PX_PER_MM)
    corners = find_tube(photo.image).corners_xy
    found_y = (corners[:, 1].min(), corners[:, 1].max())
    found_x = (corners[:, 0].min(), corners[:, 0].max())
    assert np.allclose(found_y, truth_y, atol=0.5), (found_y, truth_y)
    assert np.allclose(found_x, truth_x, atol=0.5), (found_x, truth_x)


@pytest.mark.parametrize("seed", [7, 8])
def test_a_short_pile_against_one_end_cap_is_found(seed):
    """Beads over the first 45 % of the tube only (a pile at one end cap after a rock): the
    coarse region is the rim's outline, mostly empty void, and must not be rejected as
    untextured (session 7: "no bead-filled tube found"); the interior within 1 px."""
    rng = np.random.default_rng(seed)
    pos, rad, species = wall_layer(LENGTH, SIDE, RADII, (0.5, 0.5), rng=rng)
    pile = pos[:, 0] + rad < 0.45 * LENGTH
    camera = Camera(px_per_mm=PX_PER_MM)
    photo = render(pos[pile], rad[pile], species[pile], length=LENGTH, side=SIDE,
                   facing_wall=-1, camera=camera, seed=1)
    m = camera.margin_px
    corners = find_tube(photo.image).corners_xy
    assert np.allclose((corners[:, 1].min(), corners[:, 1].max()),
                       (m, m + SIDE * 1e3 * PX_PER_MM), atol=1.0)
    assert np.allclose((corners[:, 0].min(), corners[:, 0].max()),
                       (m, m + LENGTH * 1e3 * PX_PER_MM), atol=1.0)


def test_a_wall_seen_by_a_few_segments_outranks_a_bumpy_bed_surface():
    """A periodic-rung photograph (2/5 mm, 46 cm, seed 3, control/right step 0, twin at 5
    px/mm): a 7 px empty band above a bumpy bed. Beads poking into the band hide the wall
    from 5 of the top side's 8 segments, which end at the bed's surface; the other 3 find the
    wall beyond the band. The largest group was the surface (top 6.6 px low: 10 cells of the
    top row counted as useful, I_s 0.062 off); the wall is the side."""
    path = (Path(__file__).parents[1] / "data" / "photographs"
            / "periodic_2-5mm_46cm_control_right_000.jpg")
    corners = find_tube(read_image(path)).corners_xy
    camera = Camera(px_per_mm=PX_PER_MM)
    m = camera.margin_px
    found_y = (corners[:, 1].min(), corners[:, 1].max())
    assert np.allclose(found_y, (m, m + SIDE * 1e3 * PX_PER_MM), atol=0.5), found_y
