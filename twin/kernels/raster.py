"""Z-buffered sphere rasteriser: shaded beads seen through the camera-facing wall.

Orthographic view. Photograph pixels are (row, col) with centres at (row + 0.5, col + 0.5).
Every bead is a disc of radius ``r`` [px] centred at its photograph position; at offset
``(dc, dr)`` from that centre, with ``rho^2 = dc^2 + dr^2 < r^2``, the visible surface lies
``sqrt(r^2 - rho^2)`` in front of the bead centre, so its depth behind the wall is
``depth - sqrt(r^2 - rho^2)`` [px]; the nearest surface wins (z-buffer) and gives the pixel its
label and its shading normal ``(dc, dr, -sqrt(r^2 - rho^2)) / r`` (camera frame: x right,
y down, z into the scene).

The tube interior is a rectangle, possibly rotated by the tube's tilt in the photograph; a pixel
is inside when its offset from the interior centre, rotated back by the tilt, lies within the
half sizes. Interior pixels without a bead show the void colour, the rest the background.

The photograph is cut into bands of ``band`` rows; each band owns its rows and has its own list
of beads (CSR), so the parallel loop over bands writes only its own pixels (race-free, and the
same result for any thread count).

Kernels take plain arrays, never allocate and return status codes.
"""
import math

import numpy as np
from numba import njit, prange

from ._jit import JIT, JIT_PARALLEL


@njit(**JIT)
def shade(nx, ny, nz, light, half, ambient, diffuse, specular, shininess, cutoff):
    """Lambert + Blinn-Phong: (factor on the base colour, specular add in [0, specular]).

    (nx, ny, nz): unit surface normal (camera frame, nz < 0 faces the camera);
    light, half: (3,) unit vectors from the surface towards the light and the half vector
    between light and camera. The highlight ``specular cos^shininess`` is skipped where
    ``cos < cutoff`` (chosen by the caller so that it would add under half a grey level).
    """
    lambert = nx * light[0] + ny * light[1] + nz * light[2]
    if lambert < 0.0:
        lambert = 0.0
    highlight = nx * half[0] + ny * half[1] + nz * half[2]
    spec = 0.0
    if highlight > cutoff:
        spec = specular * highlight ** shininess
    return ambient + diffuse * lambert, spec


@njit(**JIT)
def inside_interior(r, c, interior, grow=0.0):
    """Whether pixel (r, c)'s centre lies inside the (rotated) tube interior, grown by
    ``grow`` px on every side."""
    du = c + 0.5 - interior[1]
    dv = r + 0.5 - interior[0]
    u = du * interior[2] + dv * interior[3]
    v = -du * interior[3] + dv * interior[2]
    return abs(u) <= interior[4] + grow and abs(v) <= interior[5] + grow


@njit(**JIT_PARALLEL)
def rasterise(centres, radii, depths, labels, truth, gains, band_start, band_beads, band,
              interior, colours, light, half, shading, image, label_image, winner, zbuffer,
              draw_image, finished, falloff, sigma, seed):
    """Rasterise beads into a photograph and/or its label image.

    Parameters
    ----------
    centres : (M, 2) float64
        Bead centres in the photograph, (row, col) [px].
    radii, depths : (M,) float64
        Bead radius and centre depth behind the camera-facing wall [px].
    labels : (M,) int64
        Colour of each bead: 1 (colour A) or 2 (colour B).
    truth : (M,) uint8
        Label the bead gives the label image: its colour for a bead of the wall layer, 0 for a
        bead further back seen through the gaps.
    gains : (M,) float64
        Brightness factor of each bead (1 for the wall layer, less for shadowed beads behind).
    band_start : (B + 1,) int64; band_beads : (K,) int64
        CSR lists: beads overlapping band b are ``band_beads[band_start[b]:band_start[b+1]]``.
    band : int
        Rows per band; B * band >= R.
    interior : (7,) float64
        Tube interior: centre row, centre col, cos(tilt), sin(tilt), half length, half
        height, width of the tube wall's rim around it [px]. Bead pixels outside the interior
        are not drawn (beads live inside the tube).
    colours : (5, 3) float64
        RGB [0-255]: void (interior, no bead), colour A, colour B, background, tube wall
        (the rim, seen edge-on).
    light, half : (3,) float64
        Unit vectors towards the light and the Blinn half vector (camera frame).
    shading : (5,) float64
        ambient, diffuse, specular, shininess, highlight cutoff (see :func:`shade`).
    image : (R, C, 3) float32 or uint8
        Output photograph (written only if ``draw_image``): the float shading [0-255], or
        with ``finished`` the final 8-bit photograph (fall-off, noise and rounding applied
        exactly as :func:`finish` would apply them to the float shading).
    label_image : (R, C) uint8
        Output labels: 0 none, 1 A, 2 B.
    winner : (R, C) int64; zbuffer : (R, C) float64
        Work space: bead index and depth of the nearest surface per pixel.
    draw_image, finished : bool
    falloff, sigma : float; seed : int
        Used with ``finished``: fall-off fraction, noise sigma [grey levels] and noise seed,
        as in :func:`finish`.

    Returns
    -------
    int
        0, or 1 + the index of the first bead with a non-positive or non-finite radius.
    """
    rows, cols = label_image.shape
    for i in range(radii.shape[0]):
        if not (radii[i] > 0.0 and radii[i] < np.inf):
            return i + 1
    n_bands = band_start.shape[0] - 1
    ambient, diffuse, specular, shininess = shading[0], shading[1], shading[2], shading[3]
    cutoff = shading[4]
    norm = 1.0 / (0.25 * (rows * rows + cols * cols))
    seed_hash = np.uint64(splitmix64(np.uint64(seed)))
    for b in prange(n_bands):
        r0 = b * band
        r1 = min(rows, r0 + band)
        for r in range(r0, r1):
            for c in range(cols):
                zbuffer[r, c] = np.inf
                winner[r, c] = -1
        for k in range(band_start[b], band_start[b + 1]):
            i = band_beads[k]
            rad = radii[i]
            row_i, col_i = centres[i, 0], centres[i, 1]
            ra = max(r0, int(math.floor(row_i - rad)))
            rb = min(r1, int(math.ceil(row_i + rad)) + 1)
            ca = max(0, int(math.floor(col_i - rad)))
            cb = min(cols, int(math.ceil(col_i + rad)) + 1)
            rad2 = rad * rad
            for r in range(ra, rb):
                dr = r + 0.5 - row_i
                for c in range(ca, cb):
                    dc = c + 0.5 - col_i
                    rho2 = dr * dr + dc * dc
                    if rho2 >= rad2:
                        continue
                    front = depths[i] - math.sqrt(rad2 - rho2)
                    if front < zbuffer[r, c] and inside_interior(r, c, interior):
                        zbuffer[r, c] = front
                        winner[r, c] = i
        for r in range(r0, r1):
            for c in range(cols):
                i = winner[r, c]
                label_image[r, c] = 0 if i < 0 else truth[i]
                if not draw_image:
                    continue
                if i < 0:
                    k = 0 if inside_interior(r, c, interior) else \
                        4 if inside_interior(r, c, interior, interior[6]) else 3
                    factor, spec, gain = 1.0, 0.0, 1.0
                else:
                    inverse = 1.0 / radii[i]
                    nx = (c + 0.5 - centres[i, 1]) * inverse
                    ny = (r + 0.5 - centres[i, 0]) * inverse
                    # The z-buffer holds depth - sqrt(r^2 - rho^2): nz = -sqrt(...) / r.
                    nz = (zbuffer[r, c] - depths[i]) * inverse
                    factor, spec = shade(nx, ny, nz, light, half, ambient, diffuse, specular,
                                         shininess, cutoff)
                    k = labels[i]
                    gain = gains[i]
                if not finished:
                    for ch in range(3):
                        image[r, c, ch] = np.float32(gain * (colours[k, ch] * factor
                                                             + 255.0 * spec))
                    continue
                # finish()'s arithmetic on the float32 shading, exactly.
                light_gain = falloff_gain(r, c, rows, cols, norm, falloff)
                pixel_hash = np.uint64(0)
                if sigma > 0.0:
                    pixel_hash = np.uint64(splitmix64(seed_hash ^ np.uint64(r * cols + c)))
                for ch in range(3):
                    value = np.float32(gain * (colours[k, ch] * factor + 255.0 * spec))
                    value = value * light_gain
                    if sigma > 0.0:
                        value += sigma * noise_sample(pixel_hash, ch)
                    image[r, c, ch] = to_uint8(value)
    return 0


@njit(**JIT)
def splitmix64(x):
    """SplitMix64 hash of a uint64 (Steele, Lea & Flood 2014): a counter-based generator."""
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@njit(**JIT)
def noise_sample(pixel_hash, ch):
    """Approximately standard-normal sample ``ch`` (0, 1 or 2) of a pixel's hash.

    Irwin-Hall: the sum of three 7-bit uniforms (bits ``21 ch`` to ``21 ch + 20`` of
    ``pixel_hash``, a SplitMix64 hash of the pixel's counter), centred and scaled to unit
    variance (exact mean, variance 1 - 2^-14, tails cut at 3 sigma, kurtosis 2.6 instead of
    3) -- one hash gives a pixel's three channels, independent of the thread count.
    """
    bits = np.int64((pixel_hash >> np.uint64(21 * ch)) & np.uint64(0x1FFFFF))  # int64 from here
    total = (bits & 127) + ((bits >> 7) & 127) + (bits >> 14)
    # Each 7-bit uniform (k + 0.5) / 128 has mean 1/2 and variance ~1/12: the sum of three
    # has variance ~1/4, so 2 (sum - 3/2) has unit variance.
    return (total + 1.5) * (2.0 / 128.0) - 3.0


@njit(**JIT)
def falloff_gain(r, c, rows, cols, norm, falloff):
    """Illumination gain ``1 - falloff d^2 norm`` of pixel (r, c) of a (rows, cols) photograph
    (d: distance of the pixel centre from the photograph centre [px], norm: 1 / half-diagonal^2).
    """
    dr = r + 0.5 - 0.5 * rows
    dc = c + 0.5 - 0.5 * cols
    return 1.0 - falloff * (dr * dr + dc * dc) * norm


@njit(**JIT)
def to_uint8(value):
    """Round half up and clip to [0, 255] (branch-free: min/max, then truncation of >= 0)."""
    return np.uint8(min(max(value + 0.5, 0.0), 255.0))


@njit(**JIT_PARALLEL)
def finish(image, falloff, sigma, seed, out):
    """Illumination fall-off, Gaussian noise and rounding to uint8, in parallel over rows.

    image: (R, C, 3) float32 [0-255]; falloff: brightness lost at the corners [-] (quadratic in
    the distance from the centre over the half-diagonal, :func:`falloff_gain`); sigma: noise
    [grey levels], :func:`noise_sample` of the hash of pixel counter ``r C + c``; seed: int;
    out: (R, C, 3) uint8 output. Returns 0.
    """
    rows, cols = image.shape[0], image.shape[1]
    norm = 1.0 / (0.25 * (rows * rows + cols * cols))
    seed_hash = np.uint64(splitmix64(np.uint64(seed)))
    for r in prange(rows):
        for c in range(cols):
            gain = falloff_gain(r, c, rows, cols, norm, falloff)
            pixel_hash = np.uint64(0)
            if sigma > 0.0:
                pixel_hash = np.uint64(splitmix64(seed_hash ^ np.uint64(r * cols + c)))
            for ch in range(3):
                value = image[r, c, ch] * gain
                if sigma > 0.0:
                    value += sigma * noise_sample(pixel_hash, ch)
                out[r, c, ch] = to_uint8(value)
    return 0
