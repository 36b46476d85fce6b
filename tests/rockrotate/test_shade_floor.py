"""The shade floor of each bead hue (``segment._shade_floors``) against the shading physics.

A bead colour's darkest own pixels are its rim, lit by the ambient share alone; a camera
integrates over a pixel, so where the rim meets a void a boundary pixel shows a blend of the
two, and the count is unbiased when pixels at least half bead count as bead: the floor belongs
at the brightness of a pixel half rim (lit by the ambient alone), half void, within the
classification table's brightness resolution (a floor cannot be placed finer). On
``twin.render``'s photographs (ambient 0.5 of the colour in sRGB, a grey void 1.75 below the
colours' cores, JPEG 92, noise 2: the periodic rung's camera) the two-Gaussian minimum-error
threshold alone cut 0.7-1.2 below the cores, up to 0.4 above that blend, and lost 1-7 % of a
colour's pixels (here: red 3 %, blue 7 %; in the periodic closed loop blue 1-5 %, its misses);
the floor now lies within 0.08 of the blend on packing seeds 3 and 5-8 (seed 4's fit takes the
red layer behind for red's core, a separate failure).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rockrotate.segment import (EPS, N_W, W_HI, W_LO, _flat, _shade_floors, _srgb_to_linear,
                                calibrate, features)

LENGTH, SIDE, R_A, R_B = 0.12, 0.03, 1.5e-3, 2.0e-3   # tube [m], bead radii [m]


def _w(linear) -> float:
    """Log brightness (``segment.features``' w) of a linear RGB colour."""
    return float(np.mean(np.log(np.asarray(linear) + EPS)))


def _packing(rng):
    """One wall layer of discs by random sequential addition, half of them A, and a layer
    behind it."""
    pos, rad, species = [], [], []
    for layer in (0, 1):
        placed: list = []
        for _ in range(int(6 * LENGTH * SIDE / (math.pi * R_A * R_A))):
            x, z = rng.uniform(0, LENGTH), rng.uniform(-SIDE / 2, SIDE / 2)
            a = rng.random() < 0.5
            r = R_A if a else R_B
            if not (r <= z + SIDE / 2 <= SIDE - r and r <= x <= LENGTH - r):
                continue
            if any((x - x2) ** 2 + (z - z2) ** 2 < 0.9 * (r + r2) ** 2 for x2, z2, r2 in placed):
                continue
            placed.append((x, z, r))
            pos.append((x, -(SIDE / 2 - r) + layer * 2 * R_B, z))
            rad.append(r)
            species.append(0 if a else 1)
    return np.array(pos), np.array(rad), np.array(species)


@pytest.fixture(scope="module")
def photographed():
    from twin.render import Camera, render

    camera = Camera(px_per_mm=5.0, noise_sigma=2.0, jpeg_quality=92)
    pos, rad, species = _packing(np.random.default_rng(3))
    photo = render(pos, rad, species, length=LENGTH, side=SIDE, facing_wall=-1,
                   camera=camera, seed=1)
    return camera, photo


def test_each_floor_sits_at_the_half_rim_half_void_pixel(photographed):
    camera, photo = photographed
    model = calibrate(photo.image)
    assert model.shade_floor is not None and model.cores is not None
    means = np.asarray(model.means)
    w_bin = (W_HI - W_LO) / N_W
    void = _srgb_to_linear(np.asarray(camera.void) / 255.0)
    lit = [features(np.asarray([c], dtype=np.uint8))[0] for c in camera.colours]
    for k in model.cores:
        # the camera colour of this core: the nearer in log chromaticity
        colour = camera.colours[int(np.argmin([np.hypot(*(f[:2] - means[k, :2])) for f in lit]))]
        rim = _srgb_to_linear(camera.ambient * np.asarray(colour) / 255.0)   # shaded in sRGB
        w_half = _w(0.5 * (rim + void))
        floor = model.shade_floor[model.classes[k] - 1]
        assert abs(floor - w_half) <= w_bin, (colour, means[k, 2], floor, w_half)


def _sphere(rng, n, w_lit, u):
    """Samples of a shaded bead colour: the twin's factor 0.5 + 0.55 cos (cos of the view angle
    spread as over a disc's area, density 2 cos), ~2.2 in log-linear brightness per log factor;
    the rim (cos 0) lies at ``w_lit + 2.2 ln 0.5``."""
    c = np.sqrt(rng.random(n))
    return np.column_stack([u[0] + 0.05 * rng.standard_normal(n),
                            u[1] + 0.05 * rng.standard_normal(n),
                            w_lit + 2.2 * np.log(0.5 + 0.55 * c)])


def _spot(rng, n, w, sd, u):
    """Samples of one brightness ``w`` +- ``sd``: a flat void, or the layer behind."""
    return np.column_stack([u[0] + 0.05 * rng.standard_normal(n),
                            u[1] + 0.05 * rng.standard_normal(n), w + sd * rng.standard_normal(n)])


def test_a_void_spike_below_the_rims_does_not_pull_the_floor_into_the_shading():
    # blue's side: its beads, a flat grey void below their rims, its layer behind; red's side:
    # its beads and layer behind only. A two-Gaussian threshold put blue's floor 0.8 below its
    # core, inside its shading (its rims reach 1.2 below): 3 % of blue's pixels lost.
    rng = np.random.default_rng(0)
    red, blue, w_lit = (1.9, 1.4), (-0.85, -1.85), -2.3
    void, behind = (-4.27, 0.09), (-5.5, 0.35)
    parts = [_sphere(rng, 20000, w_lit, red), _sphere(rng, 20000, w_lit, blue),
             _spot(rng, 6000, *void, blue), _spot(rng, 6000, *behind, blue),
             _spot(rng, 6000, *behind, red)]
    x = np.concatenate(parts)
    means = np.array([p.mean(axis=0) for p in parts])
    covs = np.array([np.cov(p.T) for p in parts])
    weights = np.array([len(p) for p in parts], dtype=np.float64) / len(x)
    classes = np.array([1, 2, 0, 0, 0])
    flat = _flat(covs)
    assert flat.tolist() == [False, False, True, False, False]
    floors = _shade_floors(x, means, covs, weights, classes, 0, 1, flat)
    rim = w_lit + 2.2 * math.log(0.5)
    for floor in floors:
        assert floor <= rim                          # every lit bead pixel kept
        assert floor >= behind[0] + 3 * behind[1]    # the layer behind dropped
    assert floors[1] >= void[0] + 3 * void[1]        # and blue's voids
