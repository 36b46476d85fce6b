"""Photographs of the tube wall: shaded beads, z-buffered, with their exact label image.

The camera looks through the camera-facing side wall ``y = s side/2`` (``s = facing_wall``,
see :mod:`twin.protocol` for the frame and which wall faces the camera when). Orthographic
projection at ``px_per_mm``: image columns run along ``+x`` (the tube axis, left to right), image
rows run from the lab's top down, i.e. along ``-z`` when the tube is unturned (``s = -1``) and
along ``+z`` after a turn (``s = +1``): ``v = side/2 + s z``. A bead's depth behind the wall is
``side/2 - s y``.

The beads whose surface comes within ``Camera.depth_of_field`` of the wall (the layer touching it)
are drawn in full light; beads further back (up to ``Camera.behind_depth``) show through the
gaps, shadowed by ``Camera.behind_gain``, and are labelled "neither" (0), as in rockrotate's
test painter (or, with ``label_behind=True``, with their colour). The nearest visible surface
wins each pixel (z-buffer).
Interior pixels with no bead show the void colour (label 0); a rim ``Camera.wall_thickness`` wide
around the interior shows the tube wall seen edge-on (``Camera.wall``, as in rockrotate's test
painter), and the rest the background. The rim is what a photograph shows where a bed's empty
top meets the wall: without it, a void as dark as the backdrop would hide the interior edge.

Every photograph carries its exact truth: the label image (0 none, 1 A, 2 B) in the tube frame
(rows across the height from the top of the photograph, columns along x, one pixel per photograph
pixel of the untilted tube), and the tube-interior corners in the photograph.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import SimulationError
from .errors import check as _check
from .kernels.raster import finish, rasterise


def _rgb(name, value):
    ok = len(value) == 3 and all(0 <= float(v) <= 255 for v in value)
    _check(name, value, ok, "an (R, G, B) triple in [0, 255]")


@dataclass(frozen=True, slots=True, kw_only=True)
class Camera:
    """Camera and photograph options.

    Attributes
    ----------
    px_per_mm : float
        Scale [px/mm].
    margin_px : int
        Background border around the tube [px].
    background, void, wall : tuple of 3 ints
        RGB of the lab background, of the gaps between beads inside the tube and of the
        tube wall seen edge-on around the interior.
    wall_thickness : float
        Width of that rim [m] (0: none).
    colours : tuple of two RGB triples
        Bead colour A (species 0, the small beads, label 1) and B (species 1, label 2).
    depth_of_field : float
        Beads whose surface is within this distance of the camera-facing wall form the
        labelled wall layer [m].
    behind_depth : float
        Beads whose surface lies deeper, but within this distance of the wall, are drawn
        shadowed and labelled 0 [m].
    behind_gain : float
        Brightness factor of those shadowed beads [-], in [0, 1].
    label_behind : bool
        Label the shadowed beads with their colour (True) or as "neither" (False, the
        convention of rockrotate's test painter).
    tilt_in_image : bool
        Show the tube rotated by its rock angle (right-leaning: the x = L end lower).
    ambient, diffuse, specular, shininess : float
        Shading: base-colour factor ``ambient + diffuse cos(incidence)``, plus a white
        Blinn-Phong highlight ``specular cos^shininess``.
    light : tuple of 3 floats
        Direction towards the light in the camera frame (x right, y down, z into the scene;
        normalised here).
    falloff : float
        Illumination fall-off: brightness drops by this fraction at the image corners,
        quadratically with distance from the centre [-], in [0, 1).
    noise_sigma : float
        Gaussian sensor noise [grey levels of 255].
    blur_sigma : float
        Gaussian blur [px] (0: none).
    jpeg_quality : int
        JPEG round trip at this quality (1-100); 0 for none.
    seed : int
        Seed of the noise (a photograph may override it).
    band_rows : int
        Rows per parallel band of the rasteriser.
    """

    px_per_mm: float = 5.0
    margin_px: int = 24
    background: tuple = (32, 32, 32)
    void: tuple = (30, 28, 32)
    wall: tuple = (140, 140, 140)
    wall_thickness: float = 1.5e-3
    colours: tuple = ((214, 52, 40), (40, 86, 200))
    depth_of_field: float = 1.0e-3
    behind_depth: float = 12.0e-3
    behind_gain: float = 0.12
    label_behind: bool = False
    tilt_in_image: bool = False
    ambient: float = 0.5
    diffuse: float = 0.55
    specular: float = 0.25
    shininess: float = 40.0
    light: tuple = (-0.2, -0.3, -0.93)
    falloff: float = 0.0
    noise_sigma: float = 0.0
    blur_sigma: float = 0.0
    jpeg_quality: int = 0
    seed: int = 0
    band_rows: int = 16

    def __post_init__(self):
        _check("px_per_mm", self.px_per_mm, self.px_per_mm > 0 and math.isfinite(self.px_per_mm),
               "> 0")
        _check("margin_px", self.margin_px, isinstance(self.margin_px, int) and self.margin_px >= 0,
               "an integer >= 0")
        for name in ("background", "void", "wall"):
            _rgb(name, getattr(self, name))
        _check("colours", self.colours, len(self.colours) == 2, "two RGB triples (A, B)")
        for colour in self.colours:
            _rgb("colours", colour)
        _check("wall_thickness", self.wall_thickness,
               self.wall_thickness >= 0 and math.isfinite(self.wall_thickness), ">= 0 m")
        _check("depth_of_field", self.depth_of_field, self.depth_of_field >= 0, ">= 0 m")
        _check("behind_depth", self.behind_depth, self.behind_depth >= self.depth_of_field,
               ">= depth_of_field")
        _check("behind_gain", self.behind_gain, 0.0 <= self.behind_gain <= 1.0, "in [0, 1]")
        _check("falloff", self.falloff, 0.0 <= self.falloff < 1.0, "in [0, 1)")
        _check("noise_sigma", self.noise_sigma, self.noise_sigma >= 0, ">= 0")
        _check("blur_sigma", self.blur_sigma, self.blur_sigma >= 0, ">= 0")
        _check("jpeg_quality", self.jpeg_quality,
               isinstance(self.jpeg_quality, int) and 0 <= self.jpeg_quality <= 100,
               "an integer in [0, 100]")
        _check("band_rows", self.band_rows, isinstance(self.band_rows, int) and self.band_rows >= 1,
               "an integer >= 1")
        _check("light", self.light, len(self.light) == 3 and self.light[2] < 0,
               "(x, y, z) with z < 0 (towards the camera)")

    def to_dict(self) -> dict:
        """``asdict`` with tuples as lists (for TOML/JSON metadata)."""
        return {k: (list(map(list, v)) if k == "colours" else list(v) if isinstance(v, tuple)
                    else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> "Camera":
        """The camera :meth:`to_dict` wrote (a twin.toml ``[camera]`` table); options it does
        not name (written by an older version) take their current defaults."""
        return cls(**{k: (tuple(map(tuple, v)) if k == "colours" else tuple(v)
                          if isinstance(v, list) else v) for k, v in data.items()})


class Photograph:
    """A rendered photograph with its exact truth.

    Attributes
    ----------
    image : ndarray of shape (R, C, 3), uint8
        RGB photograph (after blur, fall-off, noise and the JPEG round trip, if any). With a
        JPEG round trip it is decoded from ``encoded`` on first access (writing the file
        needs only the bytes), then kept.
    labels : ndarray of shape (H, W), uint8
        Exact label image in the tube frame: 0 none, 1 A, 2 B; H across the height from the
        top of the photograph, W along x.
    corners_xy : ndarray of shape (4, 2), float64
        Tube-interior corners in the photograph, (x, y) = (col, row) [px]: x = 0 top, x = L top,
        x = L bottom, x = 0 bottom.
    encoded : bytes or None
        The JPEG file whose decoding is ``image`` (None without a JPEG round trip).
    """

    __slots__ = ("_image", "labels", "corners_xy", "encoded")

    def __init__(self, *, image, labels, corners_xy, encoded):
        if image is None and encoded is None:
            raise SimulationError("a Photograph needs its image or its JPEG bytes")
        self._image = image
        self.labels = labels
        self.corners_xy = corners_xy
        self.encoded = encoded

    @property
    def image(self) -> NDArray[np.uint8]:
        if self._image is None:
            self._image = decode_jpeg(self.encoded)
        return self._image


def _bands(rows_px, radii_px, n_rows, band):
    """CSR lists of beads per band of ``band`` rows: (band_start, band_beads)."""
    n_bands = max(1, -(-n_rows // band))
    first = np.clip(np.floor((rows_px - radii_px) / band).astype(np.int64), 0, n_bands - 1)
    last = np.clip(np.floor((rows_px + radii_px) / band).astype(np.int64), 0, n_bands - 1)
    counts = last - first + 1
    beads = np.repeat(np.arange(rows_px.size, dtype=np.int64), counts)
    offsets = np.arange(beads.size) - np.repeat(np.cumsum(counts) - counts, counts)
    band_of = np.repeat(first, counts) + offsets
    order = np.argsort(band_of, kind="stable")
    start = np.zeros(n_bands + 1, dtype=np.int64)
    np.cumsum(np.bincount(band_of, minlength=n_bands), out=start[1:])
    return start, np.ascontiguousarray(beads[order])


def _raster(centres, radii, depths, labels, truth, gains, shape, interior, camera, draw_image,
            finish_seed=None):
    """Label image and, with ``draw_image``, the float shading (R, C, 3) [0-255], or with
    ``finish_seed`` the final uint8 photograph (fall-off, noise, rounding: no blur)."""
    start, beads = _bands(centres[:, 0], radii, shape[0], camera.band_rows)
    light = np.asarray(camera.light, float)
    light /= np.linalg.norm(light)
    half = light + np.array([0.0, 0.0, -1.0])
    half /= np.linalg.norm(half)
    colours = np.array([camera.void, *camera.colours, camera.background, camera.wall],
                       dtype=np.float64)
    # Skip highlights below half a grey level: specular * cos^shininess * 255 < 0.5.
    cutoff = (0.5 / (255.0 * camera.specular)) ** (1.0 / camera.shininess) if camera.specular > 0 \
        else 2.0
    shading = np.array([camera.ambient, camera.diffuse, camera.specular, camera.shininess, cutoff])
    finished = finish_seed is not None
    dtype = np.uint8 if finished else np.float32
    image = np.empty(shape + (3,), dtype) if draw_image else np.empty((1, 1, 3), dtype)
    label_image = np.empty(shape, np.uint8)
    status = rasterise(centres, radii, depths, labels, truth, gains, start, beads,
                       camera.band_rows,
                       np.asarray(interior, float), colours, light, half, shading, image,
                       label_image, np.empty(shape, np.int64), np.empty(shape), draw_image,
                       finished, float(camera.falloff), float(camera.noise_sigma),
                       _seed(finish_seed or 0))
    if status:
        raise SimulationError(f"bead {status - 1} has radius {radii[status - 1]!r} px; "
                              "radii must be finite and > 0")
    return image, label_image


def render(positions, radii, species, *, length: float, side: float, facing_wall: int,
           camera: Camera = Camera(), tilt: float = 0.0, seed: int | None = None) -> Photograph:
    """Photograph the beads against the camera-facing wall.

    Parameters
    ----------
    positions : ndarray of shape (N, 3)
        Bead centres in the tube frame [m].
    radii : ndarray of shape (N,)
        Bead radii [m].
    species : ndarray of shape (N,), int
        0 for colour A (small), 1 for colour B (large).
    length, side : float
        Tube length L and inner side [m].
    facing_wall : int
        -1 or +1: the wall ``y = facing_wall side/2`` faces the camera.
    camera : Camera, optional
    tilt : float, optional
        Tube tilt [rad] (positive right-leaning); drawn only if ``camera.tilt_in_image``.
    seed : int, optional
        Noise seed for this photograph (default ``camera.seed``).

    Returns
    -------
    Photograph
    """
    positions = np.asarray(positions, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    species = np.asarray(species)
    n = radii.shape[0] if radii.ndim == 1 else -1
    _check("positions", positions.shape, positions.shape == (n, 3), f"of shape ({n}, 3)")
    _check("species", species.shape, species.shape == (n,), f"of shape ({n},)")
    _check("species", "values", bool(np.all((species == 0) | (species == 1))), "0 (A) or 1 (B)")
    _check("facing_wall", facing_wall, facing_wall in (-1, 1), "-1 or +1")
    _check("length", length, length > 0, "> 0 m")
    _check("side", side, side > 0, "> 0 m")
    _check("positions", "non-finite", bool(np.all(np.isfinite(positions))), "finite")
    _check("radii", "a non-positive value",
           bool(np.all((radii > 0) & np.isfinite(radii))), "finite and > 0")
    scale = camera.px_per_mm * 1e3  # [px/m]
    width, height = int(round(length * scale)), int(round(side * scale))
    _check("length * px_per_mm", width, width >= 1 and height >= 1, "at least 1 px")
    depth = 0.5 * side - facing_wall * positions[:, 1]
    keep = depth - radii <= camera.behind_depth
    front = (depth - radii <= camera.depth_of_field)[keep]
    u = (positions[keep, 0] - 0.5 * length) * scale  # from the interior centre [px]
    v = facing_wall * positions[keep, 2] * scale
    rad_px = radii[keep] * scale
    depth_px = depth[keep] * scale
    labels = species[keep].astype(np.int64) + 1
    truth = (labels if camera.label_behind else np.where(front, labels, 0)).astype(np.uint8)
    gains = np.where(front, 1.0, camera.behind_gain)
    angle = tilt if camera.tilt_in_image else 0.0
    cos_t, sin_t = math.cos(angle), math.sin(angle)
    m = camera.margin_px
    half_w = 0.5 * (width * abs(cos_t) + height * abs(sin_t))
    half_h = 0.5 * (width * abs(sin_t) + height * abs(cos_t))
    shape = (int(math.ceil(2 * half_h)) + 2 * m, int(math.ceil(2 * half_w)) + 2 * m)
    centre_r, centre_c = 0.5 * shape[0], 0.5 * shape[1]
    photo_centres = np.ascontiguousarray(np.stack(
        [centre_r + u * sin_t + v * cos_t, centre_c + u * cos_t - v * sin_t], axis=1))
    interior = (centre_r, centre_c, cos_t, sin_t, 0.5 * width, 0.5 * height,
                camera.wall_thickness * scale)
    seed = camera.seed if seed is None else seed
    # Without blur, the fall-off, noise and rounding happen in the rasteriser's shading pass
    # (the same arithmetic as _finish, one pass less over the photograph).
    fused = camera.blur_sigma == 0
    image, photo_labels = _raster(photo_centres, rad_px, depth_px, labels, truth, gains, shape,
                                  interior, camera, True, seed if fused else None)
    if angle == 0.0 and shape == (height + 2 * m, width + 2 * m):
        tube_labels = np.ascontiguousarray(photo_labels[m:m + height, m:m + width])
    else:
        tube_centres = np.ascontiguousarray(np.stack([0.5 * height + v, 0.5 * width + u], 1))
        _, tube_labels = _raster(tube_centres, rad_px, depth_px, labels, truth, gains,
                                 (height, width),
                                 (0.5 * height, 0.5 * width, 1.0, 0.0, 0.5 * width,
                                  0.5 * height, 0.0), camera, False)
    corners_uv = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [0.5 * width, 0.5 * height]
    corners_xy = np.stack([centre_c + corners_uv[:, 0] * cos_t - corners_uv[:, 1] * sin_t,
                           centre_r + corners_uv[:, 0] * sin_t + corners_uv[:, 1] * cos_t], 1)
    if not fused:
        image = _finish(image, camera, seed)
    encoded = _encode(image, camera.jpeg_quality) if camera.jpeg_quality else None
    return Photograph(image=None if encoded else image, labels=tube_labels,
                      corners_xy=corners_xy, encoded=encoded)


def _seed(seed: int) -> int:
    return int(seed) & 0x7FFFFFFFFFFFFFFF


def _finish(image, camera: Camera, seed: int):
    """Blur, illumination fall-off, sensor noise and 8-bit quantisation of the float shading."""
    import cv2

    if camera.blur_sigma > 0:
        image = cv2.GaussianBlur(image, (0, 0), camera.blur_sigma)
    out = np.empty(image.shape, np.uint8)
    finish(np.ascontiguousarray(image), float(camera.falloff), float(camera.noise_sigma),
           _seed(seed), out)
    return out


def _encode(image, quality: int) -> bytes:
    """JPEG file of an RGB uint8 photograph at ``quality``."""
    import cv2

    ok, buffer = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                              [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise SimulationError("could not encode the photograph as JPEG")
    return buffer.tobytes()


def decode_jpeg(encoded: bytes) -> NDArray[np.uint8]:
    """RGB uint8 array of a JPEG file's bytes."""
    import cv2

    decoded = cv2.imdecode(np.frombuffer(encoded, np.uint8), cv2.IMREAD_COLOR)
    if decoded is None:
        raise SimulationError("could not decode the photograph's JPEG bytes")
    return cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB)
