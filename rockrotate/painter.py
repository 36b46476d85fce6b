"""Test painter: photo-like pictures of a bead-filled tube with an exact per-pixel truth.

The painter is the project's independent yardstick for the photograph -> I_s pipeline. It
draws what a camera (the paper's Nikon D200) sees through the transparent side wall of a
tube of two bead species: spheres pressed against the wall, seen as shaded discs in a dense
random packing, with darker, shadowed beads of the layer behind showing through the voids.

Scene model (tube frame, in pixels; nothing here knows about the segmentation)
--------------------------------------------------------------------------------
- The tube interior is ``[0, length_px] x [0, height_px]``: column (x) along the tube
  length, row (y) across the flow height, y = 0 at the top; "bottom" is large y.
- Front layer: spheres touching the wall. Two touching the wall with radii r_i, r_j may
  not come closer in projection than ``2 sqrt(r_i r_j)`` (their 3-D distance is then
  r_i + r_j), so a small bead nestles slightly into a large one's silhouette; which surface
  is nearer the camera is resolved per pixel with a z-buffer.
- The packing: per block of the tube, as many bead sites as its area budget (target
  bead-area coverage of the wall) holds on average, at random positions, each A with the
  pattern's probability (species-blind counts keep the composition unbiased), then relaxed
  (Jacobi sweeps of pairwise overlap removal on a spatial hash). Near jamming a residual
  overlap of a fraction of a radius remains; the z-buffer shows the nearer surface there.
- Composition: a built-in pattern gives the local *area* fraction phi of the wall covered by
  A; for a thin wall layer that equals the local volume fraction (spheres whose centres lie
  within one radius of the wall: count ~ n_k r_k, projected area ~ r_k^2, so area ~ n_k r_k^3).
  The site probability is then ``p = (phi / r_a^2) / (phi / r_a^2 + (1 - phi) / r_b^2)``. A
  callable pattern gives ``p(u, v)`` directly.
- Shading, in linear light: Lambert from two lamps on the camera side plus an ambient term,
  a Blinn-Phong white highlight (strength ``specular``), per-bead albedo/hue variation. The
  back layer is dimmed to 6-15 % (in shadow) and has no highlight.
- Camera: exposure varying by a few per cent from photograph to photograph, illumination
  fall-off (linear across the tube, fixed in the image frame), optional wall glare band (a
  white veil on the wall), white balance, a Gaussian PSF (lens + the D200's anti-aliasing
  filter, ``optics_sigma``, plus ``blur_sigma``), optionally a Bayer mosaic and its
  demosaicing, the sRGB tone curve, optionally the camera's unsharp mask, Gaussian sensor
  noise, 8-bit quantisation and optionally a JPEG round trip (4:2:0 chroma).

Truth
-----
``labels`` (image frame) and ``tube_labels`` (tube frame) hold, for the centre of each pixel,
the species of the visible front-layer bead (1 = A, small; 2 = B, large) and 0 for voids and
the shadowed back layer, the tube wall, the background, and pixels that the wall glare helps
to saturate in every channel (their colour is lost). They come from the geometry (and, for
the glare, the exact linear picture) before PSF, noise or JPEG. A tilted tube is painted directly in the image frame (rotation maps discs to discs),
so the image-frame labels are exact too; ``tube_labels`` is the same geometry sampled on the
tube's own pixel grid and does not depend on the tilt.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from .errors import RockrotateError

__all__ = ["paint_tube", "PaintedTube", "TubeTruth", "HARD_CASES", "PATTERNS"]

PATTERNS = ("mixed", "segregated", "streamwise", "partial")

_COVERAGE = 0.86          # target bead area per wall area before relaxation [-]
_OPTICS_SIGMA = 0.5       # lens + anti-aliasing filter PSF [px]
_EXPOSURE = 0.92          # linear radiance of a fully lit albedo-1 bead [-]
_AMBIENT = 0.22           # ambient share of the lighting [-]
_BACK_SHADE = (0.06, 0.15)  # back-layer (shadowed) brightness range [-]
_VOID_ALBEDO = 0.0008     # deep void, no bead behind [-] (linear; below any front bead)
_WALL_EDGE = "#8c8c8c"    # tube wall seen edge-on around the interior
_DEPTH_SCALE = 4096.0     # z-buffer depth quantum: 1/4096 px
_STEP = 0.7               # relaxation step, fraction of a pair overlap removed per sweep
_SKIN = 1.0               # neighbour-list skin, in small radii
_SHADE_CHUNK = 131_072    # pixels shaded per pass (cache-sized temporaries)


@dataclass(frozen=True)
class TubeTruth:
    """Exact indices of a painted tube, from its tube-frame labels.

    Attributes
    ----------
    intensity_of_segregation : float
        I_s (Eq. 13) [-] over the useful cells.
    fraction_a : float
        Bead pixels of A over all bead pixels of the tube region [-].
    concentrations : ndarray of shape (rows, cols)
        C_i = A_i / (A_i + B_i) [-]; NaN where a cell is not useful.
    useful : ndarray of shape (rows, cols), bool
        Cells that count (``rockrotate.mixing.useful_cells``).
    count_a, count_b : ndarray of shape (rows, cols), int64
        Bead pixels of A and B per cell [px].
    cells_used : int
        Number of useful cells N.
    """

    intensity_of_segregation: float
    fraction_a: float
    concentrations: NDArray[np.float64]
    useful: NDArray[np.bool_]
    count_a: NDArray[np.int64]
    count_b: NDArray[np.int64]
    cells_used: int


@dataclass(frozen=True)
class PaintedTube:
    """A painted tube photograph and its exact truth.

    Attributes
    ----------
    image : ndarray of shape (H, W, 3), uint8
        RGB photograph (after PSF, noise and, if asked, the JPEG round trip).
    labels : ndarray of shape (H, W), uint8
        Truth per image pixel: 0 neither, 1 bead colour A (small), 2 bead colour B (large).
    tube_labels : ndarray of shape (height_px, length_px), uint8
        The same truth on the tube's own pixel grid: rows across the flow height (row 0 at
        the top), columns along the length.
    corners_xy : ndarray of shape (4, 2), float
        Tube-interior corners in image (x, y) [px], pixel (row i, col j) spanning
        [j, j + 1) x [i, i + 1): tube-frame (0, 0), (L, 0), (L, H), (0, H) in that order,
        i.e. top-left, top-right, bottom-right, bottom-left of the untilted tube.
    roi : tuple of 4 int or None
        ``(x0, y0, x1, y1)`` interior box (x1, y1 exclusive) when the tube is level, else None.
    tilt_deg : float
        Tube axis angle in the image [deg], counter-clockwise as seen (right end up) > 0.
    params : dict
        Every argument of :func:`paint_tube`, plus derived figures (bead counts, coverage).
    jpeg_bytes : bytes or None
        The encoded file when ``jpeg_quality`` was given (``image`` is its decoding).
    beads : dict
        The scene in the tube frame: ``xy`` (N, 2) centres (x along, y across) [px],
        ``r`` (N,) radii [px], ``z`` (N,) centre distance from the wall [px], ``species``
        (N,) uint8 (1 A, 2 B), ``front`` (N,) bool (False: the shadowed layer behind).
    """

    image: NDArray[np.uint8]
    labels: NDArray[np.uint8]
    tube_labels: NDArray[np.uint8]
    corners_xy: NDArray[np.float64]
    roi: tuple[int, int, int, int] | None
    tilt_deg: float
    params: dict = field(repr=False)
    jpeg_bytes: bytes | None = field(default=None, repr=False)
    beads: dict = field(default_factory=dict, repr=False)

    def truth(self, grid: tuple[int, int] = (4, 20), *, min_bead_fraction: float | None = None,
              min_bead_pixels: float = 1) -> TubeTruth:
        """True I_s, fraction of A and per-cell concentrations on a ``grid`` of cells.

        Cells are ``rockrotate.grid.cell_edges`` over ``tube_labels``; the useful-cell rule
        and Eq. 13 are ``rockrotate.mixing``'s, so the truth and the measurement share one
        definition.

        Parameters
        ----------
        grid : (rows, cols)
            Cells across the flow height and along the length.
        min_bead_fraction, min_bead_pixels : float, optional
            Useful-cell rule; ``None`` takes ``rockrotate.mixing.MIN_BEAD_FRACTION``.
        """
        from .grid import cell_counts
        from .mixing import (MIN_BEAD_FRACTION, concentrations, fraction_a,
                             intensity_of_segregation, useful_cells)

        fraction = MIN_BEAD_FRACTION if min_bead_fraction is None else min_bead_fraction
        count_a, count_b = cell_counts(self.tube_labels, grid)
        rule = dict(min_bead_fraction=fraction, min_bead_pixels=min_bead_pixels)
        useful = useful_cells(count_a, count_b, **rule)
        return TubeTruth(
            intensity_of_segregation=intensity_of_segregation(count_a, count_b, **rule),
            fraction_a=fraction_a(count_a, count_b),
            concentrations=concentrations(count_a, count_b, useful),
            useful=useful, count_a=count_a, count_b=count_b, cells_used=int(useful.sum()))


# The hard cases, one departure from a clean photograph each (combine with a pattern),
# and one of several milder departures together.
HARD_CASES: dict[str, dict] = {
    "falloff_40": dict(illumination_falloff=0.40),
    "noise_8": dict(noise_sigma=8.0 / 255.0),
    "jpeg_60": dict(jpeg_quality=60),
    "blur_1.5": dict(blur_sigma=1.5),
    "white_balance": dict(white_balance=(1.30, 1.0, 0.70)),
    "specular_strong": dict(specular=1.6),
    "tiny_3_4": dict(small_radius_px=3.0, large_radius_px=4.0),
    "tiny_3_5": dict(small_radius_px=3.0, large_radius_px=5.0),
    # black plastic reflects ~3 % (sRGB 46), white ~83 %, cream a yellowish white
    "black_white": dict(colors=("#2e2e2e", "#ebebeb")),
    "white_black": dict(colors=("#ebebeb", "#2e2e2e")),
    "cream_black": dict(colors=("#e8d9b0", "#2e2e2e")),
    "green_yellow": dict(colors=("#2e9e3e", "#e8c220")),
    "wall_glare": dict(wall_glare=1.4),
    "tilt_+30": dict(tilt_deg=30.0),
    "tilt_-30": dict(tilt_deg=-30.0),
    "tilt_+35": dict(tilt_deg=35.0),
    "tilt_-35": dict(tilt_deg=-35.0),
    # a real photograph has several milder defects at once
    "combined": dict(illumination_falloff=0.25, noise_sigma=4.0 / 255.0, jpeg_quality=85,
                     blur_sigma=0.7, white_balance=(1.1, 1.0, 0.9), specular=0.7,
                     tilt_deg=-8.0, demosaic=True, sharpen=0.6),
}


def paint_tube(*, seed: int, length_px: int = 1600, height_px: int = 400,
               small_radius_px: float = 7.0, large_radius_px: float = 12.0,
               colors: tuple[str, str] = ("#d03a2f", "#2f5fd0"),
               pattern: str | Callable = "mixed", volume_fraction_a: float = 0.5,
               tilt_deg: float = 0.0, margin_px: int = 80, background: str = "#202020",
               illumination_falloff: float = 0.0, noise_sigma: float = 0.0,
               jpeg_quality: int | None = None, blur_sigma: float = 0.0,
               white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0),
               specular: float = 0.35, wall_glare: float = 0.0,
               optics_sigma: float = _OPTICS_SIGMA, demosaic: bool = False,
               sharpen: float = 0.0) -> PaintedTube:
    """Paint a photograph of a bead-filled tube and its exact per-pixel truth.

    Parameters
    ----------
    seed : int
        Seed of every random choice (packing, species, shading jitter, noise).
    length_px, height_px : int
        Tube interior along the length and across the flow height [px].
    small_radius_px, large_radius_px : float
        Bead radii of species A (small) and B (large) [px]; 2 % size spread per bead.
    colors : (str, str)
        Nominal bead colours ``#RRGGBB`` of A and B (sRGB albedo).
    pattern : {"mixed", "segregated", "streamwise", "partial"} or callable
        "mixed": uniform; "segregated": A at the bottom (large rows) filling
        ``volume_fraction_a`` of the height; "streamwise": A at the left end (small columns);
        "partial": a partly segregated gradient. A callable ``p(u, v)`` of tube-frame
        fractions (u along the length, v down the height, arrays in [0, 1]) returns the
        probability that a bead site is A.
    volume_fraction_a : float
        Volume (= wall area) fraction of A for the built-in patterns [-], in [0, 1].
    tilt_deg : float
        Angle of the tube axis in the image [deg], counter-clockwise as seen, |tilt| < 90.
    margin_px : int
        Background around the tube's bounding box [px].
    background : str
        ``#RRGGBB`` behind the tube.
    illumination_falloff : float
        Relative loss of illumination from one end of the tube to the other [-], in [0, 1).
    noise_sigma : float
        Standard deviation of Gaussian sensor noise per channel [-] (fraction of full scale;
        8/255 is 8 grey levels).
    jpeg_quality : int or None
        JPEG round trip at this quality (1-100), None for none.
    blur_sigma : float
        Extra Gaussian blur (defocus) [px], on top of ``optics_sigma``.
    white_balance : (float, float, float)
        Gains on linear R, G, B (a colour cast) [-], each > 0.
    specular : float
        Strength of the white specular highlight on the beads [-], >= 0.
    wall_glare : float
        Peak of a white reflection band on the wall [-] (linear, >= 0); pixels it drives to
        saturation in every channel are labelled 0.
    optics_sigma : float
        Lens and anti-aliasing-filter PSF [px], >= 0.
    demosaic : bool
        Sample the picture through an RGGB Bayer mosaic and demosaic it bilinearly (colour
        fringes at edges, as in a camera's own JPEG).
    sharpen : float
        Amount of the camera's unsharp mask (radius 1 px) on the tone-mapped picture [-],
        >= 0: halos at edges.

    Returns
    -------
    PaintedTube

    Raises
    ------
    RockrotateError
        If an argument is out of range.
    """
    args = dict(seed=seed, length_px=length_px, height_px=height_px,
                small_radius_px=small_radius_px, large_radius_px=large_radius_px,
                colors=tuple(colors), pattern=pattern, volume_fraction_a=volume_fraction_a,
                tilt_deg=tilt_deg, margin_px=margin_px, background=background,
                illumination_falloff=illumination_falloff, noise_sigma=noise_sigma,
                jpeg_quality=jpeg_quality, blur_sigma=blur_sigma,
                white_balance=tuple(white_balance), specular=specular, wall_glare=wall_glare,
                optics_sigma=optics_sigma, demosaic=bool(demosaic), sharpen=sharpen)
    _check_args(args)
    # independent streams, so that e.g. noise or tilt never shift the packing
    rng_pack, rng_look, rng_noise = (np.random.default_rng(s)
                                     for s in np.random.SeedSequence(int(seed)).spawn(3))
    length, height = int(length_px), int(height_px)
    radii_ab = (float(small_radius_px), float(large_radius_px))
    site_prob = _site_probability(pattern, float(volume_fraction_a), radii_ab,
                                  (radii_ab[1] / length, radii_ab[1] / height))
    albedo_ab = [_srgb_to_linear(_parse_hex(c, "colors")) for c in colors]

    front = _pack(rng_pack, length, height, radii_ab, site_prob, sweeps=30)
    back = _pack(rng_pack, length, height, radii_ab, site_prob, sweeps=4)  # in shadow: rougher
    beads = _bead_table(rng_look, front, back, albedo_ab, radii_ab)
    lights = _lights(rng_look)
    glare_phase = float(rng_look.random() * 2 * np.pi)
    light_angle = math.radians(15.0 + rng_look.normal(0, 5.0))
    exposure = float(np.clip(1.0 + 0.04 * rng_look.standard_normal(), 0.9, 1.1))  # per photo

    # Geometry of the image: the tube interior rotated about its centre onto a canvas.
    theta = math.radians(float(tilt_deg))
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    half = np.array([[-length, -height], [length, -height], [length, height],
                     [-length, height]]) / 2.0
    rot = np.array([[cos_t, sin_t], [-sin_t, cos_t]])   # tube (x, y) offsets -> image offsets
    corners0 = half @ rot.T
    margin = int(margin_px)
    span = corners0.max(axis=0) - corners0.min(axis=0)
    width_img = int(math.ceil(span[0] - 1e-9)) + 2 * margin
    height_img = int(math.ceil(span[1] - 1e-9)) + 2 * margin
    centre_img = np.array([width_img, height_img]) / 2.0
    centre_tube = np.array([length / 2.0, height / 2.0])
    corners_xy = corners0 + centre_img

    def to_image(xy):
        return (xy - centre_tube) @ rot.T + centre_img

    bead_xy_img = to_image(beads["xy"])
    ids = _zbuffer((height_img, width_img), bead_xy_img, beads["r"], beads["z"])

    wb = np.asarray(white_balance, dtype=np.float32)
    glare = None
    if wall_glare > 0:
        # per-pixel tube-frame coordinates of the pixel centres (inverse rotation, rot.T)
        yy, xx = np.mgrid[0:height_img, 0:width_img].astype(np.float32)
        dx, dy = xx + float(0.5 - centre_img[0]), yy + float(0.5 - centre_img[1])
        del xx, yy
        glare = _glare_profile((cos_t * dx - sin_t * dy + centre_tube[0]) / length,
                               (sin_t * dx + cos_t * dy + centre_tube[1]) / height,
                               float(wall_glare), glare_phase)
        del dx, dy

    labels = _labels_from_ids(ids, beads)

    radiance = _shade(ids, beads, bead_xy_img, lights, float(specular))
    radiance[ids < 0] = _VOID_ALBEDO
    # the wall seen edge-on in a rim around the interior, the backdrop outside it (these
    # masks never touch a bead: every bead lies inside the interior)
    rim = max(3.0, 0.8 * radii_ab[0])
    grow = (np.abs(half) + rim) * np.sign(half)
    interior = _polygon_mask((height_img, width_img), corners_xy)
    outer = _polygon_mask((height_img, width_img), grow @ rot.T + centre_img)
    radiance[outer & ~interior] = _srgb_to_linear(_parse_hex(_WALL_EDGE, "wall"))
    outside = ~outer
    radiance[outside] = (_srgb_to_linear(_parse_hex(background, "background"))
                         * _smooth_field(rng_look, (height_img, width_img))[outside][:, None])
    del interior, outer, outside

    falloff = float(illumination_falloff)
    radiance *= exposure * _illumination(
        corners_xy, falloff, light_angle, np.arange(width_img, dtype=np.float32)[None, :] + 0.5,
        np.arange(height_img, dtype=np.float32)[:, None] + 0.5)[..., None]
    if glare is not None:
        radiance += glare[..., None]
    radiance *= wb
    if glare is not None:
        labels[_glare_saturated(radiance, glare)] = 0
        del glare
    sigma = math.hypot(float(optics_sigma), float(blur_sigma))
    if sigma > 0:
        import cv2
        radiance = cv2.GaussianBlur(radiance, (0, 0), sigmaX=sigma, sigmaY=sigma,
                                    borderType=cv2.BORDER_REFLECT)
    if demosaic:
        radiance = _bayer_round_trip(radiance)
    encoded = _linear_to_srgb(radiance)
    if sharpen > 0:
        import cv2
        soft = cv2.GaussianBlur(encoded, (0, 0), sigmaX=1.0, sigmaY=1.0,
                                borderType=cv2.BORDER_REFLECT)
        encoded += np.float32(sharpen) * (encoded - soft)
        del soft
    if noise_sigma > 0:
        saturated = radiance >= 1.0          # a saturated photosite reads full scale
        encoded += rng_noise.standard_normal(encoded.shape, dtype=np.float32) * np.float32(
            noise_sigma)
        encoded[saturated] = 1.0
        del saturated
    del radiance
    image = np.clip(np.rint(encoded * 255.0), 0, 255).astype(np.uint8)
    del encoded

    jpeg_bytes = None
    if jpeg_quality is not None:
        image, jpeg_bytes = _jpeg_round_trip(image, int(jpeg_quality))

    if tilt_deg == 0.0:
        tube_labels = labels[margin:margin + height, margin:margin + length].copy()
        roi = (margin, margin, margin + length, margin + height)
    else:
        glare_view = None
        if wall_glare > 0:
            # what the camera sees of each tube pixel: lights turned into the tube frame,
            # illumination and glare where that pixel lands in the image
            lights_tube = [(np.r_[rot.T @ d[:2], d[2]], w) for d, w in lights]

            def illumination_at(xy):
                xy_img = to_image(xy)
                return exposure * _illumination(corners_xy, falloff, light_angle,
                                                xy_img[..., 0], xy_img[..., 1])
            glare_view = dict(strength=float(wall_glare), phase=glare_phase, wb=wb,
                              lights=lights_tube, specular=float(specular),
                              illumination_at=illumination_at)
        tube_labels = _tube_frame_labels(beads, length, height, glare_view)
        roi = None

    n_front = int(front["r"].size)
    covered = float(np.count_nonzero(tube_labels)) / tube_labels.size
    params = dict(args, n_beads=n_front, n_beads_a=int(np.count_nonzero(front["species"] == 1)),
                  n_back_beads=int(back["r"].size), coverage=covered,
                  pattern=pattern if isinstance(pattern, str) else "callable")
    return PaintedTube(image=image, labels=labels, tube_labels=tube_labels,
                       corners_xy=corners_xy, roi=roi, tilt_deg=float(tilt_deg), params=params,
                       jpeg_bytes=jpeg_bytes,
                       beads={k: beads[k] for k in ("xy", "r", "z", "species", "front")})


# --------------------------------------------------------------------------- arguments
def _fail(name, value, expected):
    raise RockrotateError(f"paint_tube: {name} must be {expected}, got {value!r}")


def _check_args(a: dict) -> None:
    if not isinstance(a["seed"], (int, np.integer)):
        _fail("seed", a["seed"], "an int")
    for name in ("length_px", "height_px"):
        if not (isinstance(a[name], (int, np.integer)) and a[name] >= 8):
            _fail(name, a[name], "an int >= 8")
    rs, rl = a["small_radius_px"], a["large_radius_px"]
    if not (1.5 <= rs <= rl):
        _fail("small_radius_px", rs, f"in [1.5, large_radius_px={rl!r}]")
    if not (4 * rl <= min(a["length_px"], a["height_px"])):
        _fail("large_radius_px", rl, "at most a quarter of the tube's shorter side")
    if len(a["colors"]) != 2:
        _fail("colors", a["colors"], "two '#RRGGBB' strings")
    for c in a["colors"]:
        _parse_hex(c, "colors")
    _parse_hex(a["background"], "background")
    p = a["pattern"]
    if not (callable(p) or p in PATTERNS):
        _fail("pattern", p, f"one of {PATTERNS} or a callable p(u, v)")
    if not (0.0 <= a["volume_fraction_a"] <= 1.0):
        _fail("volume_fraction_a", a["volume_fraction_a"], "in [0, 1]")
    if not (-90.0 < a["tilt_deg"] < 90.0):
        _fail("tilt_deg", a["tilt_deg"], "in (-90, 90)")
    if not (isinstance(a["margin_px"], (int, np.integer)) and a["margin_px"] >= 0):
        _fail("margin_px", a["margin_px"], "an int >= 0")
    if not (0.0 <= a["illumination_falloff"] < 1.0):
        _fail("illumination_falloff", a["illumination_falloff"], "in [0, 1)")
    for name in ("noise_sigma", "blur_sigma", "specular", "wall_glare", "optics_sigma",
                 "sharpen"):
        if not (a[name] >= 0.0 and math.isfinite(a[name])):
            _fail(name, a[name], "finite and >= 0")
    q = a["jpeg_quality"]
    if q is not None and not (isinstance(q, (int, np.integer)) and 1 <= q <= 100):
        _fail("jpeg_quality", q, "None or an int in [1, 100]")
    wb = a["white_balance"]
    if len(wb) != 3 or not all(g > 0 and math.isfinite(g) for g in wb):
        _fail("white_balance", wb, "three finite gains > 0")


def _parse_hex(text, name) -> NDArray[np.float32]:
    s = str(text).strip()
    if len(s) != 7 or s[0] != "#":
        _fail(name, text, "'#RRGGBB'")
    try:
        value = int(s[1:], 16)
    except ValueError:
        _fail(name, text, "'#RRGGBB'")
    return np.array([(value >> 16) & 255, (value >> 8) & 255, value & 255],
                    dtype=np.float32) / 255.0


def _srgb_to_linear(c):
    c = np.asarray(c, dtype=np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _srgb_curve(c):
    c = np.asarray(c, dtype=np.float64)
    high = 1.055 * np.power(np.maximum(c, 1e-12), 1 / 2.4) - 0.055
    return np.where(c <= 0.0031308, c * 12.92, high)


_LUT_SIZE = 1 << 16
_SRGB_LUT = _srgb_curve(np.arange(_LUT_SIZE) / (_LUT_SIZE - 1)).astype(np.float32)


def _linear_to_srgb(c):
    """sRGB tone curve of linear values in [0, 1] (table of 2^16 steps: < 1e-3 of a level)."""
    idx = np.rint(np.clip(c, 0.0, 1.0) * np.float32(_LUT_SIZE - 1)).astype(np.uint16)
    return _SRGB_LUT[idx]


# --------------------------------------------------------------------------- composition
def _logistic(t, width):
    return 1.0 / (1.0 + np.exp(-np.clip(t / width, -60, 60)))


def _site_probability(pattern, vf, radii_ab, interface_uv) -> Callable:
    """Probability that a bead site at tube fractions (u, v) is A.

    ``interface_uv``: logistic width of a segregated interface along u and v [-] (one
    large-bead radius).
    """
    if callable(pattern):
        def prob(u, v):
            p = np.broadcast_to(np.asarray(pattern(u, v), dtype=np.float64), np.shape(u))
            if not np.all((p >= 0) & (p <= 1)):
                raise RockrotateError("paint_tube: pattern(u, v) must return probabilities "
                                      "in [0, 1]")
            return p
        return prob

    if pattern == "mixed":
        def area(u, v):
            return np.full(np.shape(u), vf)
    elif pattern == "segregated":
        def area(u, v):
            return _logistic(v - (1.0 - vf), interface_uv[1])
    elif pattern == "streamwise":
        def area(u, v):
            return _logistic(vf - u, interface_uv[0])
    else:  # partial: a gradient across the height and a weaker one along the length
        def area(u, v):
            return np.clip(vf + 0.55 * (v - 0.5) + 0.15 * np.cos(np.pi * u), 0.0, 1.0)

    weight_a, weight_b = 1.0 / radii_ab[0] ** 2, 1.0 / radii_ab[1] ** 2

    def prob(u, v):
        phi = area(u, v)
        return phi * weight_a / (phi * weight_a + (1.0 - phi) * weight_b)
    return prob


# --------------------------------------------------------------------------- packing
def _pack(rng, length, height, radii_ab, site_prob, *, sweeps) -> dict:
    """Dense random packing of discs in [0, length] x [0, height] following ``site_prob``.

    Returns dict with ``xy`` (N, 2) float64 centres [px], ``r`` (N,) radii [px] and
    ``species`` (N,) uint8 (1 = A, 2 = B).
    """
    r_a, r_b = radii_ab
    block = 4.0 * r_b
    nbx, nby = int(math.ceil(length / block)), int(math.ceil(height / block))
    bx0 = np.arange(nbx) * block
    by0 = np.arange(nby) * block
    bw = np.minimum(block, length - bx0)
    bh = np.minimum(block, height - by0)
    budget = (_COVERAGE * bh[:, None] * bw[None, :]).ravel()          # bead area per block
    k = int(math.ceil(_COVERAGE * block * block / (math.pi * r_a * r_a) * 1.3)) + 4
    n_blocks = nbx * nby
    ox = np.repeat(bx0[None, :], nby, axis=0).ravel()
    oy = np.repeat(by0[:, None], nbx, axis=1).ravel()
    ww = np.repeat(bw[None, :], nby, axis=0).ravel()
    hh = np.repeat(bh[:, None], nbx, axis=1).ravel()
    # stratified positions: each site of a block in its own cell of a g x g sub-grid, so
    # that the relaxation starts from fewer and smaller overlaps than uniform points give
    g = int(math.ceil(math.sqrt(k)))
    stratum = np.argsort(rng.random((n_blocks, g * g)), axis=1)[:, :k]
    x = ox[:, None] + (stratum % g + rng.random((n_blocks, k))) * (ww[:, None] / g)
    y = oy[:, None] + (stratum // g + rng.random((n_blocks, k))) * (hh[:, None] / g)
    p = site_prob(x / length, y / height)
    species = np.where(rng.random((n_blocks, k)) < p, 1, 2).astype(np.uint8)
    base = np.where(species == 1, r_a, r_b)
    radius = base * (1.0 + 0.02 * np.clip(rng.standard_normal((n_blocks, k)), -2.5, 2.5))
    # the number of sites of a block from its area budget and the sites' expected area
    # (species-blind, so that the composition stays unbiased), stochastically rounded
    mean_area = (p * (np.pi * r_a * r_a) + (1.0 - p) * (np.pi * r_b * r_b)).mean(axis=1)
    wanted = budget / mean_area
    count = np.floor(wanted + rng.random(n_blocks)).astype(np.int64)
    keep = np.arange(k)[None, :] < np.minimum(count, k)[:, None]
    xy = np.stack([x[keep], y[keep]], axis=1)
    radius = radius[keep]
    species = species[keep]
    xy = _relax(rng, xy, radius, length, height, sweeps)
    return dict(xy=xy, r=radius, species=species)


def _pairs(xy, cutoff, length, height):
    """Index pairs (i, j), i != j counted once, with centre distance < cutoff (spatial hash)."""
    n = xy.shape[0]
    nx = int(length // cutoff) + 1
    ny = int(height // cutoff) + 1
    cx = np.clip((xy[:, 0] // cutoff).astype(np.int64), 0, nx - 1)
    cy = np.clip((xy[:, 1] // cutoff).astype(np.int64), 0, ny - 1)
    cell = cy * nx + cx
    order = np.argsort(cell, kind="stable")
    counts = np.bincount(cell, minlength=nx * ny)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(n) - start[cell[order]]
    depth = int(counts.max())
    table = np.full((ny + 1, nx + 2, depth), -1, dtype=np.int64)   # padded: no bounds checks
    table[cy[order], cx[order] + 1, rank] = order
    idx = np.arange(n)
    out_i, out_j = [], []
    for ddx, ddy in ((0, 0), (1, 0), (-1, 1), (0, 1), (1, 1)):
        cand = table[cy + ddy, cx + 1 + ddx]                        # (n, depth)
        ok = cand >= 0
        if ddx == 0 and ddy == 0:
            ok &= cand > idx[:, None]
        ii = np.broadcast_to(idx[:, None], cand.shape)[ok]
        jj = cand[ok]
        d2 = ((xy[ii] - xy[jj]) ** 2).sum(axis=1)
        close = d2 < cutoff * cutoff
        out_i.append(ii[close])
        out_j.append(jj[close])
    return np.concatenate(out_i), np.concatenate(out_j)


def _relax(rng, xy, radius, length, height, sweeps):
    """Push overlapping discs apart: ``sweeps`` Jacobi sweeps, or until overlaps < 2 % of r_min.

    Contact distance of a pair: ``2 sqrt(r_i r_j)`` (two spheres touching the wall). At the
    target coverage the packing is near jamming, so some overlap of a fraction of the small
    radius remains; the z-buffer then shows the nearer surface, as for a bead a hair
    behind its neighbour.
    """
    n = xy.shape[0]
    x = np.clip(xy[:, 0], radius, length - radius)
    y = np.clip(xy[:, 1], radius, height - radius)
    skin = _SKIN * float(radius.min())
    cutoff = 2.0 * float(radius.max()) + skin
    tol = 0.02 * float(radius.min())
    pi = None
    for _ in range(sweeps):
        if pi is None or max(np.abs(x - x_ref).max(), np.abs(y - y_ref).max()) > 0.5 * skin:
            pi, pj = _pairs(np.stack([x, y], axis=1), cutoff, length, height)
            x_ref, y_ref = x.copy(), y.copy()
            contact = 2.0 * np.sqrt(radius[pi] * radius[pj])
            share_i = radius[pj] ** 2 / (radius[pi] ** 2 + radius[pj] ** 2)
        dx, dy = x[pj] - x[pi], y[pj] - y[pi]
        dist = np.hypot(dx, dy)
        overlap = contact - dist
        if pi.size == 0 or overlap.max() <= tol:
            break
        zero = dist < 1e-9
        if np.any(zero):                      # coincident centres: a random direction
            angle = rng.random(int(zero.sum())) * 2 * np.pi
            dx[zero], dy[zero], dist[zero] = np.cos(angle), np.sin(angle), 1.0
        push = np.where(overlap > tol, overlap, 0.0) * (_STEP / dist)
        push_i = push * share_i               # the lighter (smaller) bead moves more
        push_j = push - push_i
        x += np.bincount(pj, push_j * dx, n) - np.bincount(pi, push_i * dx, n)
        y += np.bincount(pj, push_j * dy, n) - np.bincount(pi, push_i * dy, n)
        np.clip(x, radius, length - radius, out=x)
        np.clip(y, radius, height - radius, out=y)
    xy = np.stack([x, y], axis=1)
    return xy


# --------------------------------------------------------------------------- beads
def _bead_table(rng, front, back, albedo_ab, radii_ab) -> dict:
    """Front and back layer concatenated, with depth of the centre, albedo and layer."""
    n_f, n_b = front["r"].size, back["r"].size
    xy = np.concatenate([front["xy"], back["xy"]])
    r = np.concatenate([front["r"], back["r"]])
    species = np.concatenate([front["species"], back["species"]])
    # centre distance from the wall: front beads touch it (a hair of jitter breaks ties),
    # back beads sit one large diameter deeper
    z = r + np.concatenate([rng.random(n_f) * 0.02 * radii_ab[0],
                            2.0 * radii_ab[1] + rng.random(n_b) * radii_ab[0]])
    albedo = np.where((species == 1)[:, None], albedo_ab[0], albedo_ab[1]).astype(np.float32)
    n = n_f + n_b
    bright = 1.0 + 0.05 * np.clip(rng.standard_normal(n), -3, 3)
    hue = 1.0 + 0.025 * np.clip(rng.standard_normal((n, 3)), -3, 3)
    albedo = np.clip(albedo * (bright[:, None] * hue), 0.0, 1.0).astype(np.float32)
    front_layer = np.arange(n) < n_f
    shade = np.where(front_layer, 1.0, rng.uniform(*_BACK_SHADE, n)).astype(np.float32)
    return dict(xy=xy, r=r, z=z, species=species, albedo=albedo, front=front_layer,
                shade=shade)


def _lights(rng):
    """Two lamps on the camera side, directions jittered per seed (camera looks along +z)."""
    out = []
    for base, weight in (((-0.35, -0.45), 0.72), ((0.45, -0.15), 0.28)):
        lx, ly = base[0] + rng.normal(0, 0.08), base[1] + rng.normal(0, 0.08)
        v = np.array([lx, ly, -1.0])
        out.append((v / np.linalg.norm(v), weight))
    return out


def _zbuffer(shape, xy, r, z):
    """Index of the bead whose surface is nearest the camera at each pixel centre, -1 if none.

    Pixel (i, j) has its centre at (x, y) = (j + 0.5, i + 0.5). Surface depth of bead k at
    a pixel: ``z_k - sqrt(r_k^2 - rho^2)``.
    """
    h, w = shape
    key = np.full(h * w, np.iinfo(np.int64).max, dtype=np.int64)
    n = r.size
    if n >= 1 << 24:
        raise RockrotateError(f"paint_tube: too many beads ({n}) for the z-buffer")
    sizes = np.ceil(r).astype(np.int64)
    for size in np.unique(sizes):
        members = np.flatnonzero(sizes == size)
        # pixel offsets from the pixel holding the centre that a disc of radius <= size can
        # reach with its centre anywhere in that pixel
        oy, ox = np.mgrid[-size:size + 1, -size:size + 1]
        near = (np.maximum(np.abs(ox) - 0.5, 0) ** 2
                + np.maximum(np.abs(oy) - 0.5, 0) ** 2) < size * size
        ox, oy = ox[near], oy[near]
        per = max(1, 4_000_000 // ox.size)
        for start in range(0, members.size, per):
            m = members[start:start + per]
            cx, cy = xy[m, 0], xy[m, 1]
            cols = np.floor(cx).astype(np.int64)[:, None] + ox
            rows = np.floor(cy).astype(np.int64)[:, None] + oy
            ddx = cols + 0.5 - cx[:, None]
            ddy = rows + 0.5 - cy[:, None]
            rho2 = ddx * ddx + ddy * ddy
            r2 = (r[m] ** 2)[:, None]
            inside = (rho2 < r2) & (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
            owner = np.broadcast_to(m[:, None], inside.shape)[inside]
            depth = z[owner] - np.sqrt(r[owner] ** 2 - rho2[inside])
            k = (np.rint(depth * _DEPTH_SCALE).astype(np.int64) << 24) | owner
            np.minimum.at(key, (rows * w + cols)[inside], k)
    ids = np.where(key == np.iinfo(np.int64).max, -1, key & ((1 << 24) - 1))
    return ids.reshape(h, w).astype(np.int32)


def _labels_from_ids(ids, beads):
    lab = np.zeros(ids.shape, dtype=np.uint8)
    hit = ids >= 0
    k = ids[hit]
    lab[hit] = np.where(beads["front"][k], beads["species"][k], 0)
    return lab


def _shade(ids, beads, xy_img, lights, specular):
    """Linear radiance (H, W, 3) float32 of the bead surfaces; zero where no bead."""
    h, w = ids.shape
    out = np.zeros((h, w, 3), dtype=np.float32)
    colour = (beads["albedo"] * (_EXPOSURE * beads["shade"])[:, None]).astype(np.float32)
    gloss = (specular * _EXPOSURE * beads["front"]).astype(np.float32)
    inv_r = (1.0 / beads["r"]).astype(np.float32)
    terms = []
    for direction, weight in lights:
        half = direction + np.array([0.0, 0.0, -1.0])
        half /= np.linalg.norm(half)
        terms.append(([float(c) for c in direction], [float(c) for c in half], float(weight)))
    rows_per = max(1, _SHADE_CHUNK // max(w, 1))
    flat_ids = ids.reshape(-1)
    flat_out = out.reshape(-1, 3)
    for row0 in range(0, h, rows_per):
        lo, hi = row0 * w, min(h, row0 + rows_per) * w
        hit = np.flatnonzero(flat_ids[lo:hi] >= 0) + lo
        if hit.size == 0:
            continue
        k = flat_ids[hit]
        rows, cols = np.divmod(hit, w)
        nx = (cols + 0.5 - xy_img[k, 0]).astype(np.float32) * inv_r[k]
        ny = (rows + 0.5 - xy_img[k, 1]).astype(np.float32) * inv_r[k]
        nz = -np.sqrt(np.maximum(1.0 - nx * nx - ny * ny, 0.0))
        diffuse = np.full(k.shape, _AMBIENT, dtype=np.float32)
        spec = np.zeros(k.shape, dtype=np.float32)
        for (lx, ly, lz), (hx, hy, hz), weight in terms:
            lam = np.maximum(nx * lx + ny * ly + nz * lz, 0.0)
            diffuse += ((1.0 - _AMBIENT) * weight) * lam
            nh = np.maximum(nx * hx + ny * hy + nz * hz, 0.0)
            for _ in range(6):        # nh^64: a Blinn-Phong lobe of a glossy plastic bead
                nh *= nh
            spec += weight * nh
        flat_out[hit] = colour[k] * diffuse[:, None] + (gloss[k] * spec)[:, None]
    return out


def _glare_profile(u, v, strength, phase):
    """White reflection band on the wall [-] (linear) at tube fractions (u, v)."""
    band = np.exp(-0.5 * ((v - 0.3) / 0.045) ** 2)
    along = 0.75 + 0.25 * np.sin(2 * np.pi * 1.3 * u + phase)
    inside = (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
    return (strength * band * along * inside).astype(np.float32)


def _polygon_mask(shape, corners_xy):
    """Pixels (H, W) bool whose centres lie in a convex polygon given in (x, y) [px]."""
    import cv2

    mask = np.zeros(shape, dtype=np.uint8)
    # OpenCV puts pixel centres at integer coordinates; ours are at +0.5. 8 bits of subpixel.
    points = np.rint((np.asarray(corners_xy) - 0.5) * 256.0).astype(np.int32)
    cv2.fillConvexPoly(mask, points, 1, lineType=cv2.LINE_8, shift=8)
    return mask.astype(bool)


def _smooth_field(rng, shape, *, amplitude=0.15, nodes=(6, 9)):
    """A smooth random brightness field 1 +- amplitude [-] (an uneven backdrop)."""
    import cv2

    coarse = 1.0 + amplitude * (2.0 * rng.random(nodes) - 1.0)
    return cv2.resize(coarse.astype(np.float32), (shape[1], shape[0]),
                      interpolation=cv2.INTER_CUBIC)


def _illumination(corners_xy, falloff, angle, x, y):
    """Relative illumination [-] at image points (x, y) [px]: 1 at one end of the tube.

    Linear along the image direction ``angle`` [rad] from the x axis, from 1 to
    ``1 - falloff`` over the tube's extent (``corners_xy``); x and y broadcast.
    """
    direction = np.array([math.cos(angle), math.sin(angle)])
    proj = corners_xy @ direction
    lo, hi = float(proj.min()), float(proj.max())
    t = (x * np.float32(direction[0]) + y * np.float32(direction[1]) - np.float32(lo))
    t = np.clip(t / np.float32(hi - lo), 0.0, 1.0)
    return (1.0 - falloff * t).astype(np.float32)


_GLARE_FLOOR = 0.02   # glare below this never counts as the cause of a saturation [-]


def _glare_saturated(final_linear, glare):
    """Pixels whose every channel saturates with the wall glare's help: colour unknowable.

    ``final_linear`` (H, W, 3) is the linear picture before PSF and noise; specular
    highlights away from the glare stay bead pixels (their share of a bead does not depend
    on its size).
    """
    return (glare > _GLARE_FLOOR) & (final_linear >= 1.0).all(axis=-1)


def _bayer_round_trip(radiance):
    """Linear RGB -> RGGB mosaic -> bilinear demosaic (OpenCV) -> linear RGB, in [0, 1]."""
    import cv2

    rgb = np.clip(radiance, 0.0, 1.0)
    mosaic = np.empty(rgb.shape[:2], dtype=np.float32)
    mosaic[0::2, 0::2] = rgb[0::2, 0::2, 0]
    mosaic[0::2, 1::2] = rgb[0::2, 1::2, 1]
    mosaic[1::2, 0::2] = rgb[1::2, 0::2, 1]
    mosaic[1::2, 1::2] = rgb[1::2, 1::2, 2]
    raw = np.rint(mosaic * 65535.0).astype(np.uint16)
    # OpenCV names the pattern by its second row: "BayerBG" is the RGGB layout
    out = cv2.cvtColor(raw, cv2.COLOR_BayerBG2RGB)
    return out.astype(np.float32) * np.float32(1.0 / 65535.0)


def _jpeg_round_trip(image, quality):
    import cv2

    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(image[..., ::-1]),
                           [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RockrotateError("paint_tube: JPEG encoding failed")
    decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    return np.ascontiguousarray(decoded[..., ::-1]), buf.tobytes()


def _tube_frame_labels(beads, length, height, glare_view=None):
    """Truth on the tube's own pixel grid (the same geometry, unrotated).

    Only the front layer can give a label, and no back bead is ever nearer than a front one
    at a pixel that a front bead covers, so the back layer is left out. With wall glare the
    tube pixels are shaded as the camera sees them, to find those the glare saturates.
    """
    keys = ("xy", "r", "z", "species", "front", "albedo", "shade")
    front = {k: beads[k][beads["front"]] for k in keys}
    ids = _zbuffer((height, length), front["xy"], front["r"], front["z"])
    labels = _labels_from_ids(ids, front)
    if glare_view is not None:
        scene = _shade(ids, front, front["xy"], glare_view["lights"], glare_view["specular"])
        scene[ids < 0] = _VOID_ALBEDO
        rows, cols = np.mgrid[0:height, 0:length].astype(np.float32) + np.float32(0.5)
        scene *= glare_view["illumination_at"](np.stack([cols, rows], axis=-1))[..., None]
        glare = _glare_profile(cols / length, rows / height, glare_view["strength"],
                               glare_view["phase"])
        scene += glare[..., None]
        scene *= glare_view["wb"]
        labels[_glare_saturated(scene, glare)] = 0
    return labels
