"""A single photograph's I_s does not depend on the colour fit's seed.

``measure_image(image, seed=s)`` fits one colour mixture to the image; EM from different
starting points splits a bead colour's continuous shading into components at different
places, and the labelling rules that follow must read the same bead colours from every such
fit. The photographs are ``twin.render``'s (independent of the painter the rules were tuned
on; see ``test_twin_photographs``), measured at fit seeds 0-5 against the issue's hard-case
gate, |dI_s| <= 0.02, at each seed.
"""
from __future__ import annotations

import numpy as np
import pytest

from test_twin_photographs import CAMERAS, GRID, HARD_MAX, LENGTH, PATTERNS, SIDE, _packing

FIT_SEEDS = range(6)


def _photo(camera: str, pattern: str):
    from twin.render import Camera, render

    index = list(PATTERNS).index(pattern)   # the packing test_twin_photographs draws for it
    pos, rad, species = _packing(np.random.default_rng(1000 + index), PATTERNS[pattern])
    cam = Camera(**{**dict(px_per_mm=5.0, margin_px=40), **CAMERAS[camera]})
    return render(pos, rad, species, length=LENGTH, side=SIDE, facing_wall=-1, camera=cam,
                  seed=1)


def _errors(camera: str, pattern: str) -> dict[int, float]:
    from rockrotate.grid import cell_counts
    from rockrotate.measure import measure_image
    from rockrotate.mixing import intensity_of_segregation

    photo = _photo(camera, pattern)
    truth = intensity_of_segregation(*cell_counts(photo.labels, GRID))
    return {seed: round(measure_image(photo.image, grid=GRID, seed=seed)
                        .intensity_of_segregation - truth, 4) for seed in FIT_SEEDS}


@pytest.mark.parametrize("pattern", ["bottom", "mixed"])
def test_large_black_beads_below_white_ones_at_every_fit_seed(pattern):
    # small white beads over large black ones: from fit seeds 1-4 ("bottom") and 4
    # ("mixed") the fit split black into its lit faces and a heavier rim component, the rims
    # became black's core and its lit faces "neither": -0.19 to -0.22 and -0.064
    errors = _errors("white_black", pattern)
    assert max(abs(e) for e in errors.values()) <= HARD_MAX, errors


# Measured 2026-12-14 (max |dI_s| over the four patterns and fit seeds 0-5): black_white
# 0.0170, white_black 0.0071, cream_black 0.0163. black_white read -0.0239 from fit seed 4
# on "left" while black's core was whichever component the fit made heaviest (a narrow lit
# one at w -3.77, 0.08 of the pixels, beside a broad one of its shading and the layer behind
# at -4.21, 0.29: the broad one put the lit-face threshold 0.4 low and the layer behind's
# specular spots passed as black lit faces); now black's lit brightness is where its density
# stops rising above its core, and its floor the mean of its components and those just below
# (-0.0089). white_black read -0.0201 from fit seed 1 on "left" while white's shading was a
# component's all-or-nothing (now the light floor, bin by bin).
@pytest.mark.slow
@pytest.mark.parametrize("camera", ["black_white", "white_black", "cream_black"])
def test_dark_and_light_colours_at_every_fit_seed(camera):
    errors = {pattern: _errors(camera, pattern) for pattern in PATTERNS}
    worst = max(abs(e) for per_seed in errors.values() for e in per_seed.values())
    assert worst <= HARD_MAX, errors
