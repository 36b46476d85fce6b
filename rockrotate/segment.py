"""Two bead colours and "neither": a colour model fitted to the photograph, no colours needed.

Feature space
-------------
Pixel values are taken as sRGB-encoded, converted to linear light ``c`` and logged:
``l = log(c + EPS)``. Then ``w = mean(l)`` is the log brightness and
``u = ((l_r - l_g) / sqrt 2, (l_r + l_g - 2 l_b) / sqrt 6)`` the log chromaticity. Shading of a
sphere and the illumination scale all channels alike, so in this space they shift ``w`` only and
leave ``u`` alone; a white-balance cast shifts ``u`` by a constant.

Model
-----
A Gaussian mixture of ``K`` components in ``(u1, u2, w - f(p, q))``, where ``f`` is a smooth
illumination field (a quadratic polynomial over the tube frame, ``p`` along, ``q`` across, both
in [-1/2, 1/2]) fitted jointly by expectation-maximisation (EM segmentation with bias-field
correction, Huber-robust). A component of a flat surface (no brightness spread beyond its
noise: a void, the backdrop) is never a bead colour, since a sphere's shading spreads a bead
colour's pixels in ``w``. Of the colour clusters nearly as heavy as the heaviest lit one (a
cluster is unlit when its brightest component lies a shadow's gap below that of a substantial
other), the brightest (bead faces are lit; voids and the layer behind are dark and can
outweigh a bead colour) and the brightest of those nearly as heavy as it and unlike it
(another hue, or the same hue but ``SHADOW_GAP[0]`` brighter or darker) are the cores of the
bead colours (tight in chromaticity, allowing for the sensor noise that spreads a dark
colour's log chromaticity more than a light one's); when that second one is only the first's
shadow (same hue, a shadow's gap darker, far lighter) the beads have one colour. Other components join a core when they are
its own shading or highlight; the rest are "neither" (the shadowed layer of beads behind,
voids).

With two distinct hues each pixel takes the hue of the nearer core (pooled chromaticity
metric, so a pixel that blends two beads goes to the one covering more of it; highlights,
brighter than both cores, go to the more probable colour), and is "neither" below that hue's
shade floor, found from the hue's brightness histogram (the trough below its shading, or a
minimum-error threshold where the shadow overlaps it without one, :func:`_shade_floors`), or
when a "neither" component of another hue (a void, the layer behind of the other colour)
explains it better than its hue's bead colour does (that colour's chromaticity density times
a flat density over its shading), unless it is a blend of the two bead colours
(an edge pixel between two beads) or, brighter than the colour's core, of a bead colour and
white light (a highlight). With hues too alike (black and white, say) each pixel takes the
class of largest posterior mass, and the lighter colour ends halfway in log brightness down
to the darker one's core (its light floor, applied bin by bin: where the fit places a
component of its rims and blends a little higher or lower, the table hardly moves). Pixels
that a flat surface's component explains better than
the bead colour they would take are neither. A clipped pixel (a channel at full scale) has no
colour to read: it takes the bead colour that encloses it (a specular highlight inside its
bead), else it is neither (a glare band, ``kernels._clipped_label``).

A dark colour (black) has a rim as dark as a void or as the shadowed layer of light beads
behind the wall layer, and its highlights are as bright as a light colour's blurred edge.
Such pixels are that colour only on a dark bead's disc: a dim one when a lit face of the
colour (brighter than its core by ``LIT_ABOVE_CORE``) lies within about a bead radius, a
bright one when the colour encloses it (the dark-disc rule: flagged table entries that
``kernels.classify_tube`` resolves from the pixels around, at the bead-size check's probe
distance). With one hue for both (black and white) a light bead in shadow or blurred has the
dark colour's look too: the dark colour's lit pixels count only inside a bead of theirs (not
in a gap between light beads), and a light pixel as dim as a highlight on a dark bead is
that dark colour where it encloses it.

Without given
colours A is the colour whose lit bead faces are smaller; with ``colors`` the colours are
matched to the nominal ones after fitting one gain per channel (which absorbs a white-balance
cast).

Full-resolution pixels are classified through a look-up table over quantised
``(u1, u2, w - f)`` (:func:`lookup_table`), inside one Numba pass that also counts per cell
(:mod:`rockrotate.kernels`). The fit runs on a few thousand tube pixels, binned for EM; its
kernels (EM, k-means++ start, binning, illumination field, the shade floors' histograms) are
:mod:`rockrotate.gmm`.
"""
from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import RockrotateError

__all__ = ["ColourModel", "calibrate", "log_table", "features", "lookup_table", "parse_colors",
           "EPS", "MAX_MAHALANOBIS"]

EPS = 1e-3                 # linear-light offset before the log [-] (~3/255 in sRGB)
N_COMPONENTS = 6           # mixture components [-]
CHROMA_DISTINCT = 3.0      # chromaticity distance of two different hues [Mahalanobis]
SHADOW_GAP = (1.0, 3.2)    # log-brightness gap of a colour's own shadow below it [-]
MIN_COLOUR_WEIGHT = 0.04   # least share of the tube's pixels of a bead colour [-]
FALLBACK_WEIGHT = 0.15     # least weight of a chromatically broad bead colour [-]
RIVAL_SHARE = 0.7          # a second-colour candidate this close in mass to the heaviest [-]
SHADOW_WEIGHT = 0.3        # a same-hue cloud lighter than this fraction of the main one [-]
SATURATED = 0.5            # log-chromaticity magnitude of a clearly saturated colour [-]
FLOOR_DEPTH = 1.5          # deepest a colour's shade floor lies below its core [-]: a lit
                           # bead's rim, lit by the ambient share (>= ~0.2) alone
SHADE_RANGE = 0.6          # log-brightness range of one colour's shading around its core [-]
FLAT_SHADE = 0.1           # least brightness spread beyond noise of a shaded bead colour [-]
BLEND_SLACK = 0.1          # chromaticity slack of a blend of two colours about the ideal one [-]
TIGHT_FACTOR = 2.0         # a bead colour is at most this much broader in chromaticity than the
                           # tightest shaded component (dark voids and blends are broader) [-]
DARK_GAP = SHADOW_GAP[0]   # two hues this far apart in core log brightness: the darker one is
                           # a dark colour (its dim pixels need a disc, :func:`_flag_dim_dark`)
LIT_ABOVE_CORE = 0.15       # a dark bead's lit face: this much brighter than its colour's core
                           # (mid-shading) [-]; a shadowed layer behind or a void stays below
NOISY_SIGMA = 2.0 / 255.0  # least sensor noise (sRGB [0, 1]) read from every component's
                           # chromaticity spread of a noisy photograph (a clean one: far less)
MAX_MAHALANOBIS = 25.0     # squared Mahalanobis distance of an unseen colour [-]
U_LO, U_HI, N_U = -4.0, 4.0, 64        # LUT axes of log chromaticity
W_LO, W_HI, N_W = -7.5, 1.5, 96        # LUT axis of illumination-corrected log brightness
POLY_DEGREE = 2            # illumination field: total degree in (p, q)
_MODEL_VERSION = 1


# --------------------------------------------------------------------------- features
def _srgb_to_linear(v):
    v = np.asarray(v, dtype=np.float64)
    out = np.divide(v, 12.92, out=np.empty_like(v))
    # the power (the costly part) only where it is taken
    return np.power((v + 0.055) / 1.055, 2.4, out=out, where=~(v <= 0.04045))


@functools.lru_cache(maxsize=4)
def log_table(bits: int) -> NDArray[np.float64]:
    """``log(linear(v) + EPS)`` for every raw value ``v`` of a ``bits``-bit channel (8 or 16)."""
    n = 1 << int(bits)
    table = np.log(_srgb_to_linear(np.arange(n) / (n - 1)) + EPS)
    table.setflags(write=False)
    return table


def _bits(dtype) -> int:
    if dtype == np.uint8:
        return 8
    if dtype == np.uint16:
        return 16
    raise RockrotateError(f"pixel values must be uint8 or uint16 here, got {dtype}")


def features(pixels: NDArray) -> NDArray[np.float64]:
    """Features ``(u1, u2, w)`` of raw RGB pixels (..., 3) uint8/uint16 -> (..., 3) float64."""
    table = log_table(_bits(pixels.dtype))
    lr, lg, lb = table[pixels[..., 0]], table[pixels[..., 1]], table[pixels[..., 2]]
    return np.stack([(lr - lg) * (1 / math.sqrt(2)), (lr + lg - 2 * lb) * (1 / math.sqrt(6)),
                     (lr + lg + lb) / 3.0], axis=-1)


def _poly_terms() -> list[tuple[int, int]]:
    return [(d, e) for d in range(POLY_DEGREE + 1) for e in range(POLY_DEGREE + 1)
            if d + e <= POLY_DEGREE]


def _design(pq: NDArray) -> NDArray:
    return np.stack([pq[:, 0] ** d * pq[:, 1] ** e for d, e in _poly_terms()], axis=1)


def poly_matrix(coef: NDArray) -> NDArray[np.float64]:
    """Coefficients of :func:`_poly_terms` as the (4, 4) array ``coef[d, e]`` of the kernel."""
    out = np.zeros((4, 4))
    for (d, e), c in zip(_poly_terms(), coef):
        out[d, e] = c
    return out


# --------------------------------------------------------------------------- the model
@dataclass(frozen=True, slots=True, kw_only=True)
class ColourModel:
    """A fitted colour model: mixture components in ``(u1, u2, w)`` and their labels.

    Attributes
    ----------
    means : tuple of K (u1, u2, w)
        Component means (log chromaticity, illumination-corrected log brightness).
    covariances : tuple of K 3x3 tuples
        Component covariances.
    weights : tuple of K float
        Mixture weights (sum 1).
    classes : tuple of K int
        Label of each component: 0 neither, 1 colour A (small beads), 2 colour B.
    colour_a, colour_b : str
        Typical lit colour of A and B as ``#RRGGBB`` (for overlays and reports); ``#000000``
        for a colour absent from the model (beads of one colour only).
    pinned : bool
        True when the classes were matched to user-given nominal colours.
    shade_floor : (float, float) or None
        For two distinct hues: the log brightness below which a pixel of A's (B's) hue is
        neither (a shadowed bead behind, a void). None: hues too alike, each pixel takes the
        most probable class.
    cores : (int, int) or None
        Components at the heart of A and B (two distinct hues): pixels no brighter than the
        cores take the hue of the nearer core (a linear rule that splits a blended edge pixel
        evenly), brighter ones (highlights) that of the more probable colour.
    dark_floor : (int, float, float) or None
        ``(label, floor, core_w)`` of the darker colour when it is dark: hues too alike (e.g.
        black and white; pixels between its floor, a minimum-error threshold against the
        shadow below but no deeper than ``SHADE_RANGE`` below the mean brightness of its
        components and those below its core within their reach, and its lit brightness
        ``core_w``, where its components' summed density stops rising above its core, are
        that colour, its components below the core too, cut at the floor bin by bin), or
        two hues whose cores lie
        ``DARK_GAP`` or more apart in brightness (black and cream; the floor is its shade
        floor). Its pixels dimmer than its lit faces, and the bright "neither" ones, are then
        decided by their surroundings (the dark-disc rule, :func:`_flag_dim_dark`).
    context_px : int or None
        Probe distance [px] of the rule that gives a highlight on a dark bead to the bead
        (about half a small bead's radius, from the bead sizes); None: the default.
    light_floor : (int, float) or None
        ``(label, floor)`` of the lighter colour when the hues are too alike (black and
        white): its pixels below ``floor``, halfway in log brightness between its core and
        the darker colour's lit brightness (``dark_floor``'s ``core_w``), are neither
        (blends with the darker colour, the layer behind).
    """

    means: tuple
    covariances: tuple
    weights: tuple
    classes: tuple
    colour_a: str = "#ff0000"
    colour_b: str = "#0000ff"
    pinned: bool = False
    shade_floor: tuple | None = None
    cores: tuple | None = None
    dark_floor: tuple | None = None
    context_px: int | None = None
    light_floor: tuple | None = None
    _arrays: dict = field(default=None, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self):
        k = len(self.means)
        if not (k >= 2 and len(self.covariances) == k and len(self.weights) == k
                and len(self.classes) == k):
            raise RockrotateError("colour model: means, covariances, weights and classes must "
                                  "have one entry per component (at least 2)")
        labels = set(int(c) for c in self.classes)
        if not (labels <= {0, 1, 2} and labels & {1, 2}):
            raise RockrotateError(f"colour model: classes must lie in {{0, 1, 2}} and include a "
                                  f"bead colour, got {self.classes}")
        means = np.asarray(self.means, dtype=np.float64)
        covs = np.asarray(self.covariances, dtype=np.float64)
        weights = np.asarray(self.weights, dtype=np.float64)
        if means.shape != (k, 3) or covs.shape != (k, 3, 3) or not np.all(np.isfinite(means)):
            raise RockrotateError("colour model: means must be (K, 3) and covariances (K, 3, 3)")
        try:
            np.linalg.cholesky(covs)
        except np.linalg.LinAlgError:
            raise RockrotateError("colour model: a covariance is not positive definite") from None
        if not (np.all(weights > 0) and abs(weights.sum() - 1.0) < 1e-6):
            raise RockrotateError("colour model: weights must be > 0 and sum to 1")
        object.__setattr__(self, "_arrays", dict(
            means=means, covs=covs, weights=weights,
            classes=np.asarray(self.classes, dtype=np.int64)))

    # arrays --------------------------------------------------------------
    @property
    def arrays(self) -> dict:
        """``means`` (K, 3), ``covs`` (K, 3, 3), ``weights`` (K,), ``classes`` (K,) arrays."""
        return self._arrays

    @classmethod
    def from_arrays(cls, means, covs, weights, classes, **kwargs) -> "ColourModel":
        """Build from arrays (rounded to 12 significant digits so JSON round-trips exactly)."""
        def rounded(v):   # nested lists of floats -> nested tuples
            return tuple(map(rounded, v)) if isinstance(v, list) else float(f"{v:.12g}")

        def tup(a):
            return rounded(np.asarray(a, dtype=np.float64).tolist())
        weights = np.asarray(weights, dtype=np.float64)
        return cls(means=tup(means), covariances=tup(covs), weights=tup(weights / weights.sum()),
                   classes=tuple(int(c) for c in classes), **kwargs)

    # persistence ---------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-ready dictionary (with a format version)."""
        return dict(format="rockrotate.ColourModel", version=_MODEL_VERSION,
                    means=[list(m) for m in self.means],
                    covariances=[[list(r) for r in c] for c in self.covariances],
                    weights=list(self.weights), classes=list(self.classes),
                    colour_a=self.colour_a, colour_b=self.colour_b, pinned=bool(self.pinned),
                    shade_floor=None if self.shade_floor is None else list(self.shade_floor),
                    cores=None if self.cores is None else [int(k) for k in self.cores],
                    dark_floor=None if self.dark_floor is None else list(self.dark_floor),
                    context_px=self.context_px,
                    light_floor=None if self.light_floor is None else list(self.light_floor))

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "colour model") -> "ColourModel":
        """Inverse of :meth:`to_dict`; RockrotateError naming ``source`` if malformed."""
        try:
            if data.get("format") != "rockrotate.ColourModel":
                raise KeyError("format")
            return cls(means=tuple(tuple(float(x) for x in m) for m in data["means"]),
                       covariances=tuple(tuple(tuple(float(x) for x in r) for r in c)
                                         for c in data["covariances"]),
                       weights=tuple(float(x) for x in data["weights"]),
                       classes=tuple(int(c) for c in data["classes"]),
                       colour_a=str(data.get("colour_a", "#ff0000")),
                       colour_b=str(data.get("colour_b", "#0000ff")),
                       pinned=bool(data.get("pinned", False)),
                       shade_floor=None if data.get("shade_floor") is None else tuple(
                           float(v) for v in data["shade_floor"]),
                       cores=None if data.get("cores") is None else tuple(
                           int(v) for v in data["cores"]),
                       dark_floor=None if data.get("dark_floor") is None else (
                           int(data["dark_floor"][0]), float(data["dark_floor"][1]),
                           float(data["dark_floor"][2])),
                       context_px=None if data.get("context_px") is None else int(
                           data["context_px"]),
                       light_floor=None if data.get("light_floor") is None else (
                           int(data["light_floor"][0]), float(data["light_floor"][1])))
        except RockrotateError as error:
            raise RockrotateError(f"{source}: {error}") from None
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise RockrotateError(f"{source}: not a rockrotate colour model ({error})") from None

    def save(self, path: str | os.PathLike) -> Path:
        """Write the model as JSON, atomically."""
        from .io.write import write_json

        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ColourModel":
        """Read a model written by :meth:`save`."""
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise RockrotateError(f"{path}: no such calibration file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise RockrotateError(f"{path}: not a JSON colour model ({error})") from None
        if not isinstance(data, dict):
            raise RockrotateError(f"{path}: not a rockrotate colour model")
        return cls.from_dict(data, source=str(path))

    def swapped(self) -> "ColourModel":
        """The same model with colours A and B exchanged."""
        swap = {0: 0, 1: 2, 2: 1}
        return ColourModel(means=self.means, covariances=self.covariances, weights=self.weights,
                           classes=tuple(swap[int(c)] for c in self.classes),
                           colour_a=self.colour_b, colour_b=self.colour_a, pinned=self.pinned,
                           shade_floor=None if self.shade_floor is None else self.shade_floor[::-1],
                           cores=None if self.cores is None else self.cores[::-1],
                           dark_floor=None if self.dark_floor is None else (
                               3 - int(self.dark_floor[0]), *self.dark_floor[1:]),
                           context_px=self.context_px,
                           light_floor=None if self.light_floor is None else (
                               3 - int(self.light_floor[0]), self.light_floor[1]))


def lookup_table(model: ColourModel) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
    """Label per quantised ``(u1, u2, w - f)`` bin, and the bin axes ``(u_lo, u_scale, w_lo,
    w_scale)`` (cached per model)."""
    return _lookup_table_cached(model)


@functools.lru_cache(maxsize=8)
def _lookup_table_cached(model):
    from .kernels import build_lut

    arr = model.arrays
    prec = np.linalg.inv(arr["covs"])
    _, logdet = np.linalg.slogdet(2 * np.pi * arr["covs"])
    log_norms = np.log(arr["weights"]) - 0.5 * logdet
    axes = np.array([U_LO, N_U / (U_HI - U_LO), W_LO, N_W / (W_HI - W_LO)])
    lut = np.zeros((N_U, N_U, N_W), dtype=np.uint8)
    floor = (np.array([0.0, *model.shade_floor]) if model.shade_floor is not None
             else np.array([np.inf, 0.0, 0.0]))
    hue = _core_rule(model)
    cov_u = np.ascontiguousarray(arr["covs"][:, :2, :2])
    _, logdet_u = np.linalg.slogdet(2 * np.pi * cov_u)
    build_lut(arr["means"], np.ascontiguousarray(prec), log_norms,
              np.ascontiguousarray(np.linalg.inv(cov_u)), np.log(arr["weights"]) - 0.5 * logdet_u,
              arr["classes"], axes, N_U, N_W, floor, *hue,
              np.array(model.dark_floor if model.dark_floor is not None else (0.0, 0.0, 0.0),
                       dtype=np.float64), lut)
    if model.shade_floor is not None and model.cores is not None:
        from .gmm import lut_neither

        # bins a neither component (void, the layer behind) explains better than the hue's
        # bead colour: a bead pixel's brightness spreads evenly over its colour's shading
        top = np.array([arr["means"][k, 2] for k in model.cores]) + 0.5 * SHADE_RANGE
        span = np.maximum(top - np.asarray(model.shade_floor), SHADE_RANGE)
        lin = np.stack([_linear_of(arr["means"][k]) for k in model.cores])
        # a real blend strays from the ideal linear mixture (optics, gamma, JPEG): its
        # chromaticity is as certain as the cores' and BLEND_SLACK
        ka, kb = model.cores
        blend_precision = np.linalg.inv(0.5 * (arr["covs"][ka, :2, :2] + arr["covs"][kb, :2, :2])
                                        + BLEND_SLACK ** 2 * np.eye(2))
        # a neither component of a bead colour's hue is that colour's shadow or its layer
        # behind: the shade floor splits it from the colour, not this rule
        roles = arr["classes"].copy()
        for k in np.flatnonzero(roles == 0):
            if any(_chroma_distance(arr["means"][k], arr["covs"][k], arr["means"][j],
                                    arr["covs"][j]) < CHROMA_DISTINCT for j in model.cores):
                roles[k] = -1
        if np.any(roles == 0):
            lut_neither(lut, arr["means"], np.ascontiguousarray(prec), log_norms,
                        np.ascontiguousarray(np.linalg.inv(cov_u)),
                        np.log(arr["weights"]) - 0.5 * logdet_u, roles, axes,
                        -np.log(span), np.maximum(lin, 1e-6), blend_precision,
                        np.array([arr["means"][k, 2] for k in model.cores]))
    if model.light_floor is not None:
        # the lighter colour ends halfway down to the darker one, bin by bin
        centres = W_LO + (np.arange(lut.shape[2]) + 0.5) / axes[3]
        block = lut[:, :, centres < model.light_floor[1]]
        block[block == int(model.light_floor[0])] = 0
        lut[:, :, centres < model.light_floor[1]] = block
    _flat_surfaces_neither(lut, axes, arr["means"], prec, log_norms, arr["classes"],
                           _flat(arr["covs"]) & (arr["classes"] == 0))
    if model.dark_floor is not None:
        dark = int(model.dark_floor[0])
        light = arr["classes"] == 3 - dark
        # the lit-face and glint rules only where hue cannot tell a light bead in shadow, or
        # blurred, from the dark colour (black and white)
        light_w = (float(np.average(arr["means"][light, 2], weights=arr["weights"][light]))
                   if light.any() and model.cores is None else None)
        _flag_dim_dark(lut, axes, dark, float(model.dark_floor[2]), light_w,
                       float(model.dark_floor[1]))
    lut.setflags(write=False)
    return lut, axes


def _flag_dim_dark(lut, axes, label: int, core_w: float, light_w: float | None,
                   floor_w: float = -np.inf) -> None:
    """Flag the bins that a dark colour's beads decide by their surroundings (in place).

    The dark colour's bins dimmer than its lit faces (``core_w + LIT_ABOVE_CORE``) get
    ``kernels.DISC_FLAG``: such a pixel is that colour only on a dark bead's disc, near one of
    its lit faces; elsewhere it is a void or the shadowed layer behind, which can be as dark
    as a black bead's rim. The "neither" bins at least as bright as its core get
    ``kernels.HIGHLIGHT_FLAG`` and its label: such a pixel (a highlight) is that colour where
    the colour encloses it (``kernels._flagged_label``).

    With ``light_w`` (the light colour's mean shading; given for two colours of one hue, such
    as black and white, where hue cannot tell a light bead in shadow or blurred from the dark
    colour): the dark colour's brighter bins get ``kernels.FACE_FLAG``, such a pixel is a lit
    face only inside its bead (the layer behind, light beads in shadow, and a light bead's
    blurred rim reach a dark colour's lit shading too, but in gaps between light beads), and
    the light colour's bins between the dark core and ``light_w`` get ``kernels.GLINT_FLAG``:
    a highlight on a dark bead is as bright as a light bead's shaded rim, and is the dark
    colour where that encloses it. Its bins below ``floor_w`` (its dark floor) are then
    neither: there the voids lie, which one broad component can hold together with the
    colour when compression or noise blurs the gap between them.
    """
    from .kernels import DISC_FLAG, FACE_FLAG, GLINT_FLAG, HIGHLIGHT_FLAG

    w_lo, w_scale = axes[2], axes[3]
    centres = w_lo + (np.arange(lut.shape[2]) + 0.5) / w_scale
    dim = centres < core_w + LIT_ABOVE_CORE
    block = lut[:, :, dim]
    block[block == label] |= DISC_FLAG
    lut[:, :, dim] = block
    bright = centres >= core_w
    block = lut[:, :, bright]
    block[block == 0] = HIGHLIGHT_FLAG | label
    lut[:, :, bright] = block
    if light_w is None:
        return
    block = lut[:, :, ~dim]
    block[block == label] |= FACE_FLAG
    lut[:, :, ~dim] = block
    below = centres < floor_w
    block = lut[:, :, below]
    block[block == label | DISC_FLAG] = 0
    lut[:, :, below] = block
    glint = bright & (centres < light_w)
    block = lut[:, :, glint]
    block[block == 3 - label] |= GLINT_FLAG
    lut[:, :, glint] = block


def _flat_surfaces_neither(lut, axes, means, prec, log_norms, classes, surfaces) -> None:
    """Bins that a flat surface's component (a void, :func:`_flat`) explains better than the
    bead colour they were given: neither (in place).

    Only the bins within 4 standard deviations of each such component are looked at; there
    its weighted density is compared with the summed density of the components of the bin's
    label.
    """
    u_lo, u_scale, w_lo, w_scale = axes
    lo = np.array([u_lo, u_lo, w_lo])
    scale = np.array([u_scale, u_scale, w_scale])
    size = np.array(lut.shape)
    for k in np.flatnonzero(surfaces):
        half = 4.0 * np.sqrt(np.diag(np.linalg.inv(prec[k])))
        first = np.clip(np.floor((means[k] - half - lo) * scale).astype(int), 0, size - 1)
        last = np.clip(np.floor((means[k] + half - lo) * scale).astype(int), 0, size - 1)
        idx = np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(first, last)], indexing="ij")
        centre = np.stack([lo[d] + (idx[d] + 0.5) / scale[d] for d in range(3)], axis=-1)
        diff = centre[..., None, :] - means                      # (..., K, 3)
        log_d = log_norms - 0.5 * np.einsum("...ki,kij,...kj->...k", diff, prec, diff)
        box = tuple(idx)
        label = lut[box]
        bead = np.full(label.shape, -np.inf)
        for c in (1, 2):
            members = classes == c
            if members.any():
                with np.errstate(divide="ignore"):
                    mass = np.log(np.exp(log_d[..., members]).sum(axis=-1))
                bead = np.where(label == c, mass, bead)
        lut[box] = np.where((label > 0) & (log_d[..., k] > bead), 0, label)


def _core_rule(model: ColourModel):
    """Core means (2, 2), pooled chromaticity precision (2, 2), the highlight level and
    whether highlights are assigned by hue direction."""
    arr = model.arrays
    if model.cores is None:
        return np.zeros((2, 2)), np.eye(2), np.inf, False
    ka, kb = model.cores
    mu = np.ascontiguousarray(arr["means"][[ka, kb], :2])
    pooled = 0.5 * (arr["covs"][ka, :2, :2] + arr["covs"][kb, :2, :2])
    bright = float(max(arr["means"][ka, 2], arr["means"][kb, 2]) + 0.5 * SHADE_RANGE)
    # highlights by direction from neutral when both colours are clearly saturated
    by_angle = bool(np.hypot(mu[:, 0], mu[:, 1]).min() >= SATURATED)
    return mu, np.ascontiguousarray(np.linalg.inv(pooled)), bright, by_angle


# --------------------------------------------------------------------------- mixture fitting
def _log_resp(x, means, covs, weights):
    """Log responsibilities (N, K) and the mean log-likelihood of the samples."""
    from .gmm import gmm_log_resp

    x = np.ascontiguousarray(x, dtype=np.float64)
    dim = x.shape[1]
    prec = np.ascontiguousarray(np.linalg.inv(covs))
    _, logdet = np.linalg.slogdet(covs)
    log_norms = np.log(weights) - 0.5 * (logdet + dim * math.log(2 * math.pi))
    log_r = np.empty((x.shape[0], means.shape[0]))
    mean_ll = gmm_log_resp(x, np.ascontiguousarray(means, dtype=np.float64), prec, log_norms,
                           log_r)
    return log_r, mean_ll


_REG = np.diag([2e-3, 2e-3, 2e-3])   # covariance floor [log units^2]: quantisation, noise


def _em(x, counts, means, covs, weights, n_iter, tol=1e-5):
    """Weighted EM on points ``x`` (N, 3) with multiplicities ``counts`` (N,) (Numba)."""
    from .gmm import gmm_em

    means = np.ascontiguousarray(means, dtype=np.float64).copy()
    covs = np.ascontiguousarray(covs, dtype=np.float64).copy()
    weights = np.ascontiguousarray(weights, dtype=np.float64).copy()
    if gmm_em(np.ascontiguousarray(x, dtype=np.float64),
              np.ascontiguousarray(counts, np.float64), means, covs, weights,
              np.diag(_REG).copy(), int(n_iter), float(tol)) < 0:
        raise RockrotateError("colour model: the mixture fit lost a positive definite "
                              "covariance")
    return means, covs, weights


def _kmeans_pp(x, counts, k, rng):
    """k-means++ start (weighted, 10 Lloyd steps): means (k, 3), covariances, weights."""
    from .gmm import kmeans_init

    x = np.ascontiguousarray(x, dtype=np.float64)
    centres, covs, weights = np.empty((k, 3)), np.empty((k, 3, 3)), np.empty(k)
    kmeans_init(x, np.ascontiguousarray(counts, np.float64), rng.random(k), np.diag(_REG).copy(),
                10, centres, covs, weights)
    return centres, covs, weights


_EM_BIN = (0.25, 0.25, 0.15)   # bin size of the points the mixture is fitted to (u1, u2, w)


def _binned(x):
    """Collapse points onto a grid of ``_EM_BIN`` cells: bin means (B, 3) and counts (B,).

    The fit sees the same distribution from far fewer points (a bin's mean, not its centre,
    stands for its points, so a tight grey cloud stays tight).
    """
    from .gmm import bin_points

    x = np.ascontiguousarray(x, dtype=np.float64)
    means, counts = np.empty_like(x), np.empty(x.shape[0])
    size = np.asarray(_EM_BIN, dtype=np.float64)
    m = bin_points(x, size, 1 << 22, means, counts)
    if m >= 0:
        return means[:m], counts[:m]
    idx = np.floor(x / size).astype(np.int64)     # a very wide spread
    _, inverse, counts = np.unique(idx, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    sums = np.stack([np.bincount(inverse, weights=x[:, d], minlength=counts.size)
                     for d in range(3)], axis=1)
    return sums / counts[:, None], counts.astype(np.float64)


def _weighted_lstsq(design, target, weight):
    """Least squares of ``design @ coef = target`` with weights, by the normal equations.

    The design holds a few low-order polynomial terms of coordinates in [-0.5, 0.5] (well
    conditioned), so the (T, T) normal equations are accurate and far cheaper than an SVD of
    the (N, T) system; a singular system falls back to the minimum-norm SVD solution.
    """
    weighted = design * weight[:, None]
    try:
        return np.linalg.solve(weighted.T @ design, weighted.T @ target)
    except np.linalg.LinAlgError:
        sw = np.sqrt(weight)[:, None]
        return np.linalg.lstsq(design * sw, target * sw[:, 0], rcond=None)[0]


def _fit_field(x, pq_design, log_r, means, covs, fixed_constant):
    """Robust weighted least squares for the log-illumination field.

    Each sample's target is its ``w`` minus its components' mean brightness (weighted by
    responsibility over variance); Huber reweighting (at 1.5 standard deviations) keeps
    samples that fit no component's brightness (voids taken for beads) from bending the field.
    """
    r = np.exp(log_r)
    inv_var = 1.0 / covs[:, 2, 2]
    weight = r @ inv_var
    target = x[:, 2] - (r @ (means[:, 2] * inv_var)) / weight
    design = pq_design if not fixed_constant else pq_design[:, 1:]
    robust = np.ones_like(weight)
    coef = np.zeros(design.shape[1])
    for _ in range(4):
        coef = _weighted_lstsq(design, target, weight * robust)
        z = np.abs(target - design @ coef) * np.sqrt(weight)
        robust = np.where(z <= 1.5, 1.0, 1.5 / np.maximum(z, 1e-12))
    if fixed_constant:
        coef = np.r_[0.0, coef]
    return coef


@dataclass
class _Sample:
    """Pixels drawn from one image's tube region, for fitting."""

    feat: NDArray       # (N, 3) u1, u2, w (no illumination correction)
    design: NDArray     # (N, T) polynomial design over tube-frame (p, q)
    coef: NDArray       # (T,) current illumination field


def _corrected(feat, design, coef) -> NDArray:
    """Features with the illumination field taken off the log brightness."""
    out = feat.copy()
    out[:, 2] -= design @ coef
    return out


def _field_points(sample: _Sample) -> tuple[NDArray, NDArray]:
    """Features and design of every ``FIELD_STRIDE``-th sample, the ones the field is fitted
    to (contiguous copies: take them once per sample and fit)."""
    return (np.ascontiguousarray(sample.feat[::FIELD_STRIDE]),
            np.ascontiguousarray(sample.design[::FIELD_STRIDE]))


def _field(sample: _Sample, points, means, covs, weights, *, fixed_constant: bool,
           rounds: int):
    """Illumination field of one sample under a mixture: ``rounds`` of (responsibilities
    under the current field, Huber-robust least squares) on its ``points``
    (:func:`_field_points`), starting from ``sample.coef``."""
    from .gmm import field_fit

    coef = np.array(sample.coef, dtype=np.float64)
    feat, design = points
    if field_fit(feat, design, np.ascontiguousarray(means, dtype=np.float64),
                 np.ascontiguousarray(covs, dtype=np.float64),
                 np.ascontiguousarray(weights, dtype=np.float64), coef,
                 1 if fixed_constant else 0, int(rounds), HUBER_STEPS, 1.5) == 0:
        return coef
    coef = np.array(sample.coef, dtype=np.float64)     # singular: the SVD path
    for _ in range(rounds):
        xs = _corrected(sample.feat, sample.design, coef)
        log_r, _ = _log_resp(xs, means, covs, weights)
        coef = _fit_field(sample.feat, sample.design, log_r, means, covs, fixed_constant)
    return coef


EM_ITERATIONS = (10, 4, 4, 6)      # EM iterations before each field round and after the last
HUBER_STEPS = 2                    # Huber reweightings of one field fit
FIELD_STRIDE = 4                   # the field is fitted to every FIELD_STRIDE-th sample


def _fit_mixture(samples: list[_Sample], *, seed: int, n_components: int = N_COMPONENTS):
    """EM with illumination fields: mixture on binned corrected features, field on samples.

    Returns the mixture's means, covariances and weights, and the samples' features under
    their final fields (N, 3)."""
    rng = np.random.default_rng(seed)
    # the samples' features under their current fields (:func:`_corrected`), in one buffer
    feat = np.concatenate([s.feat for s in samples])
    rows = np.cumsum([0] + [s.feat.shape[0] for s in samples])

    def correct():
        for s, a, b in zip(samples, rows[:-1], rows[1:]):
            np.subtract(s.feat[:, 2], s.design @ s.coef, out=feat[a:b, 2])

    correct()
    x, counts = _binned(feat)
    points = [_field_points(s) for s in samples]
    means, covs, weights = _kmeans_pp(x, counts, n_components, rng)
    for n_iter in EM_ITERATIONS[:-1]:
        means, covs, weights = _em(x, counts, means, covs, weights, n_iter=n_iter)
        for s, p in zip(samples, points):
            # the first image's field has no constant (the mixture's w is relative to it)
            s.coef = _field(s, p, means, covs, weights, fixed_constant=(s is samples[0]),
                            rounds=1)
        correct()
        x, counts = _binned(feat)
    means, covs, weights = _em(x, counts, means, covs, weights, n_iter=EM_ITERATIONS[-1])
    return means, covs, weights, feat


def fit_field(model: ColourModel, sample: _Sample, rounds: int = 4) -> NDArray:
    """Illumination field (with its constant: exposure) of one image under a fixed model."""
    arr = model.arrays
    start = _Sample(feat=sample.feat, design=sample.design, coef=np.zeros(sample.design.shape[1]))
    return _field(start, _field_points(start), arr["means"], arr["covs"], arr["weights"],
                  fixed_constant=False, rounds=rounds)


# --------------------------------------------------------------------------- labelling
def _linear_of(mean) -> NDArray:
    """Linear RGB (3,) of a feature vector ``(u1, u2, w)`` (the inverse of the log features;
    may hold values <= 0 where the colour is darker than ``EPS``)."""
    u1, u2, lw = mean
    l_r = lw + u1 / math.sqrt(2) + u2 / math.sqrt(6)
    l_g = lw - u1 / math.sqrt(2) + u2 / math.sqrt(6)
    l_b = lw - 2 * u2 / math.sqrt(6)
    return np.exp([l_r, l_g, l_b]) - EPS


def _lit_colour(means, weights, members) -> NDArray:
    """Typical sRGB colour (3,) in [0, 1] of a group: its brightest-heavy component mean."""
    m = means[members]
    w = weights[members]
    j = members[int(np.argmax(w * np.exp(m[:, 2])))]
    lin = np.clip(_linear_of(means[j]), 0, 1)
    return np.where(lin <= 0.0031308, lin * 12.92, 1.055 * lin ** (1 / 2.4) - 0.055)


def _hex(rgb) -> str:
    v = np.clip(np.round(np.asarray(rgb) * 255), 0, 255).astype(int)
    return "#{:02x}{:02x}{:02x}".format(*v)


def parse_colors(colors) -> tuple[NDArray, NDArray] | None:
    """``("#RRGGBB", "#RRGGBB")`` or ``"#RRGGBB,#RRGGBB"`` -> two sRGB (3,) arrays in [0, 1]."""
    if colors is None:
        return None
    if isinstance(colors, str):
        colors = [c for c in colors.split(",")]
    colors = [str(c).strip() for c in colors]
    out = []
    if len(colors) != 2:
        raise RockrotateError(f"colors must be two '#RRGGBB' values (A first), got {colors!r}")
    for c in colors:
        s = c[1:] if c.startswith("#") else c
        if len(s) != 6:
            raise RockrotateError(f"colors: {c!r} is not '#RRGGBB'")
        try:
            out.append(np.array([int(s[i:i + 2], 16) for i in (0, 2, 4)]) / 255.0)
        except ValueError:
            raise RockrotateError(f"colors: {c!r} is not '#RRGGBB'") from None
    return out[0], out[1]


def _match_pinned(lit_1, lit_2, nominal_a, nominal_b) -> bool:
    """True if group 1 is A: the pairing whose per-channel gains explain the colours best."""
    def cost(obs_a, obs_b):
        la = np.log(_srgb_to_linear(obs_a) + EPS) - np.log(_srgb_to_linear(nominal_a) + EPS)
        lb = np.log(_srgb_to_linear(obs_b) + EPS) - np.log(_srgb_to_linear(nominal_b) + EPS)
        gain = 0.5 * (la + lb)       # one gain per channel: white balance and exposure
        return float(((la - gain) ** 2 + (lb - gain) ** 2).sum())
    return cost(lit_1, lit_2) <= cost(lit_2, lit_1)


def _chroma_distance(m1, c1, m2, c2) -> float:
    """Mahalanobis distance of two chromaticities under the sum of their covariances."""
    d0, d1 = float(m1[0] - m2[0]), float(m1[1] - m2[1])
    a, b, c = (float(c1[0][0] + c2[0][0]), float(c1[0][1] + c2[0][1]),
               float(c1[1][1] + c2[1][1]))
    return math.sqrt(max(c * d0 * d0 - 2.0 * b * d0 * d1 + a * d1 * d1, 0.0) / (a * c - b * b))


_NOISE_SIGMAS = np.geomspace(1e-3, 0.3, 64)   # sensor noise levels of an sRGB value [-]


@functools.lru_cache(maxsize=1)
def _noise_quadrature() -> tuple[NDArray, NDArray, NDArray]:
    """The 8-bit values in [0, 1] (the abscissae of ``log_table(8)``), and the nodes and
    weights (summing to 1) of 24-point Gauss-Hermite quadrature against a standard normal
    (constants, computed once: the nodes cost more than the rest of :func:`_noise_spread`)."""
    values = np.linspace(0.0, 1.0, log_table(8).size)
    nodes, wts = np.polynomial.hermite_e.hermegauss(24)
    out = values, nodes, wts / wts.sum()
    for a in out:
        a.setflags(write=False)
    return out


def _noise_spread(w, sigma) -> NDArray[np.float64]:
    """Standard deviation of ``l = log(linear(v) + EPS)`` when the sRGB value ``v`` in [0, 1]
    at log brightness ``w`` carries Gaussian noise ``sigma`` (clipped to the value range):
    the log chromaticity spread that sensor noise alone gives a colour there [-]."""
    table = log_table(8)
    values, nodes, wts = _noise_quadrature()
    v0 = np.interp(np.asarray(w, dtype=np.float64), table, values)
    v = np.clip(v0[..., None] + np.asarray(sigma, dtype=np.float64)[..., None] * nodes, 0, 1)
    lv = np.log(_srgb_to_linear(v) + EPS)
    mean = lv @ wts
    return np.sqrt(np.maximum((lv - mean[..., None]) ** 2 @ wts, 0.0))


def _noise_levels(means, spread) -> NDArray[np.float64]:
    """Sensor noise (sRGB, [0, 1]) that would spread each component's chromaticity as much as
    it is, at its brightness (the largest tried where even that stays below it) [-]."""
    w = np.asarray(means)[:, 2]
    grid = _noise_spread(w[:, None], _NOISE_SIGMAS[None, :])   # (K, S), rising in sigma
    return np.array([np.interp(s, np.maximum.accumulate(g), _NOISE_SIGMAS)
                     for g, s in zip(grid, spread)])


def _flat(covs) -> NDArray[np.bool_]:
    """Components of a flat surface (a void, the backdrop): no shading in their brightness.

    Independent noise in the three log channels gives ``var(w) = tr(cov_u) / 6`` whatever
    the channels' levels; a shaded sphere's pixels spread in ``w`` well beyond that (its
    rim is darker than its lit face at the same chromaticity), so a component whose excess
    brightness spread stays below ``FLAT_SHADE`` shows one flat colour, never a bead's. The
    test is decisive only where noise is small against shading: a component spread over
    more than ``2 FLAT_SHADE`` in ``w`` (noise, JPEG artefacts, blends) is never called flat.
    """
    excess = covs[:, 2, 2] - (covs[:, 0, 0] + covs[:, 1, 1]) / 6.0
    return (excess < FLAT_SHADE ** 2) & (covs[:, 2, 2] < (2.0 * FLAT_SHADE) ** 2)


def _colour_clusters(means, covs, members=None) -> list[list[int]]:
    """Components chained by "same hue, brightness within SHADE_RANGE": one bead colour's
    lit face and rim may be split over several components.

    Pairs are joined nearest first, and never so that a cluster would hold two components
    of distinct hues: a component of edge pixels that blend two colours lies near both and
    would otherwise chain them into one.
    """
    k = means.shape[0]
    members = list(range(k)) if members is None else [int(m) for m in members]
    dist = {(i, j): _chroma_distance(means[i], covs[i], means[j], covs[j])
            for i in members for j in members if j > i}
    sd_w = np.sqrt(covs[:, 2, 2])
    group = {i: {i} for i in members}
    for (i, j), d in sorted(dist.items(), key=lambda item: item[1]):
        reach = max(SHADE_RANGE, 2.0 * min(sd_w[i], sd_w[j]))
        if d >= CHROMA_DISTINCT or abs(means[i][2] - means[j][2]) >= reach:
            continue
        gi, gj = group[i], group[j]
        if gi is gj or any(dist[min(a, b), max(a, b)] >= CHROMA_DISTINCT
                           for a in gi for b in gj):
            continue
        gi |= gj
        for m in gj:
            group[m] = gi
    out: list[list[int]] = []
    for i in members:
        if min(group[i]) == i:
            out.append(sorted(group[i]))
    return out


def _lit_core(cluster, means, weights, clean=None, noise=None) -> int:
    """A colour cluster's core: its brightest component within ``RIVAL_SHARE`` of the
    heaviest's weight (bead faces are lit; a dimmer component as heavy holds the colour's
    rims, or voids and the shadowed layer behind of its brightness), of those marked
    ``clean`` (tight without allowing for noise) where the cluster has any. With ``noise``
    (each component's noise level, :func:`_noise_levels`, given for a noisy photograph) the
    least noisy component is a candidate too: noise splits one colour over several
    components, and a dimmer, heavier one mixes in the rims, shadows and layer behind."""
    whole = cluster
    if clean is not None and any(clean[j] for j in cluster):
        cluster = [j for j in cluster if clean[j]]
    top = max(float(weights[j]) for j in cluster)
    eligible = [j for j in cluster if weights[j] >= RIVAL_SHARE * top]
    if noise is not None:
        eligible.append(min(whole, key=lambda j: noise[j]))
    return max(eligible, key=lambda j: means[j][2])


def _label_components(means, covs, weights, colors, x=None):
    """Classes of the components: of the colour clusters (:func:`_colour_clusters`, flat
    surfaces left out, :func:`_flat`) within ``RIVAL_SHARE`` of the heaviest lit one (not
    ``SHADOW_GAP[0]`` darker at its brightest than a cluster of ``SHADOW_WEIGHT`` of its mass
    or more), the brightest
    one's heaviest component, and the brightest of those unlike it (another hue, or the same
    hue at least ``SHADOW_GAP[0]`` brighter or darker) within ``RIVAL_SHARE`` of it and of the
    heaviest lit one of them, are the cores of the two bead colours, unless the second is the
    first's own shadow (same hue, darker by a shadow's gap, much lighter in weight): then the
    beads have one colour.

    Every other component joins a core only when it is that colour's own shading or
    highlight: its chromaticity is the core's (and nearer to it than to the other core) and
    its brightness within ``SHADE_RANGE`` of the core's, or brighter than both cores
    (a highlight). Darker ones (shadowed beads behind, voids) and ones between two bead
    colours of the same chromaticity (e.g. a grey between black and white beads) are neither,
    except that with one hue for both a component nearer the lighter core in brightness is
    the lighter colour's, down to its light floor halfway to the darker colour's lit
    brightness, and one below the darker core is the darker colour's, down to its dark
    floor (both cut bin by bin in the look-up table).

    Returns ``(classes, hex_a, hex_b, shade_floors, cores, dark_floor, light_floor)``
    (:class:`ColourModel`'s fields of those names).
    """
    # bead colours are tight in chromaticity (one albedo); broad components are mixtures of
    # edges, glare or shadow and never a core
    a, b, c = covs[:, 0, 0], covs[:, 0, 1], covs[:, 1, 1]   # largest eigenvalue of each 2x2
    spread = np.sqrt(0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b))
    # a flat surface's component (a void, the backdrop) is never a bead colour
    flat = _flat(covs)
    if flat.all():
        flat[:] = False
    k1 = k2 = None
    # tight components first; if they hold one colour only, look again among all (a bead
    # colour that absorbed glare or edges can be broad) before calling the beads one colour
    # Sensor noise spreads a dark colour's log chromaticity several times more than a light
    # one's (the log's slope, and clipping at black): a component is tight too when its
    # spread is within TIGHT_FACTOR of what the least noise that explains any component's
    # spread gives at its brightness. A cluster's core is one of its tight-by-spread
    # components where it has any: the noise-tight rest are its darker, noisier shading
    # (and in a noisy photograph the least noisy one may be it, :func:`_lit_core`).
    clean = (spread <= max(0.3, TIGHT_FACTOR * spread[~flat].min())) & ~flat
    levels = _noise_levels(means, spread)
    sigma = float(levels[~flat].min())
    noisy = levels if sigma >= NOISY_SIGMA else None
    expected = _noise_spread(means[:, 2], np.full(means.shape[0], sigma))
    tight = clean | (spread <= TIGHT_FACTOR * expected) & ~flat
    for fallback in (False, True):
        clusters = _colour_clusters(means, covs, np.flatnonzero(tight))
        if fallback:   # broad components as they are: chained, they would join every hue
            clusters += [[int(k)] for k in np.flatnonzero(~tight & ~flat)]
        mass = [float(weights[c].sum()) for c in clusters]
        order = [clusters[i] for i in np.argsort(mass)[::-1]]
        # of the clusters nearly as heavy as the heaviest, the lit one (bead faces are lit;
        # a void or the layer behind, dark, can outweigh a bead colour)
        # a cluster whose brightest component lies a shadow's gap below that of a
        # substantial other one (a void and the layer behind, chained) is no lit bead face
        top_w = [float(means[cl, 2].max()) for cl in order]
        masses = [float(weights[cl].sum()) for cl in order]
        lit = [cl for n, cl in enumerate(order)
               if not any(masses[m] >= SHADOW_WEIGHT * masses[n]
                          and top_w[m] > top_w[n] + SHADOW_GAP[0] for m in range(len(order)))]
        lit = lit or order
        top_mass = float(weights[lit[0]].sum())
        heavy = [cl for cl in lit if float(weights[cl].sum()) >= RIVAL_SHARE * top_mass]
        first = max(heavy, key=lambda cl: means[max(cl, key=lambda j: weights[j])][2])
        order = [first] + [cl for cl in order if cl is not first]
        k1 = _lit_core(order[0], means, weights, clean, noisy)
        mass_1 = float(weights[order[0]].sum())
        k2 = None
        candidates = []
        heads = [_lit_core(cl, means, weights, clean, noisy) for cl in order]
        # a colour of the first one's hue a shadow's gap brighter (white beside black) can
        # be split over clusters (its shading spans more than SHADE_RANGE): together they
        # weigh against being the first colour's highlight
        lighter = sum(float(weights[cl].sum()) for cl, j in zip(order[1:], heads[1:])
                      if means[j][2] >= means[k1][2] + SHADOW_GAP[0]
                      and _chroma_distance(means[j], covs[j], means[k1], covs[k1])
                      < CHROMA_DISTINCT)
        for cluster, k in zip(order[1:], heads[1:]):
            mass_2 = float(weights[cluster].sum())
            if mass_2 < MIN_COLOUR_WEIGHT:
                continue   # too few pixels for a bead colour (a void, a shadow speck)
            if fallback and not (weights[k] >= FALLBACK_WEIGHT
                                        and means[k][2] >= means[k1][2] - SHADOW_GAP[0]):
                continue   # a broad second colour must be substantial and not a shadow
            same_hue = _chroma_distance(means[k], covs[k], means[k1], covs[k1]) < CHROMA_DISTINCT
            gap = means[k1][2] - means[k][2]
            if same_hue and gap <= -SHADOW_GAP[0]:
                mass_2 = lighter
            if same_hue and mass_2 < SHADOW_WEIGHT * mass_1:
                continue   # the first colour's own shadow or highlight, not a second colour
            if not same_hue or abs(gap) >= SHADOW_GAP[0]:
                candidates.append((k, mass_2, same_hue))
        if candidates:
            # of the candidates nearly as heavy as the heaviest, one of another hue than the
            # first colour (a second hue is firmer evidence of a second bead colour than a
            # brightness step, which shading and voids make too), the brightest of those: bead
            # faces are lit, voids show the shadowed inside of the packing (a dark, noisy void
            # cluster can outweigh a bead colour). Rivals of the first colour's hue only
            # (black and white beads): the brightest too, for the same reason: the fit may
            # split the second colour into its lit faces and a heavier component of its rims
            # (with the voids and the layer behind as dark), which as its core left the lit
            # faces "neither" (twin.render's large black beads beside white ones: from 4 fit
            # seeds in 6, -0.21 in I_s). Nearly as heavy means against the first
            # colour too: a heavier void does not push a bead colour out of the rivals.
            # The heaviest is weighed among the lit candidates only: one a shadow's gap
            # darker than a substantial candidate of another hue than the first colour (the
            # voids and the layer behind of both colours, chained into one unlit cluster,
            # below the second colour's lit faces) would, as ``top``, push those faces out of
            # the rivals and make the layer behind that colour's core. A candidate of the
            # first colour's hue above it (that colour's own shading) says nothing: black
            # beads lie a shadow's gap below cream beads' shaded rims.
            lit_mass = [m for k, m, _ in candidates
                        if not any(not same and m2 >= SHADOW_WEIGHT * m
                                   and means[j][2] > means[k][2] + SHADOW_GAP[0]
                                   for j, m2, same in candidates)]
            top = min(max(lit_mass or [m for _, m, _ in candidates]), mass_1)
            rivals = [c for c in candidates if c[1] >= RIVAL_SHARE * top]
            other_hue = [k for k, _, same in rivals if not same]
            k2 = max(other_hue or [k for k, _, _ in rivals], key=lambda k: means[k][2])
            break
    if k2 is None:
        return _single_colour(means, covs, weights, [k1], colors, flat)
    cores = [[k1], [k2]]
    core_stats = [(means[k1], covs[k1]), (means[k2], covs[k2])]
    (m1, c1), (m2, c2) = core_stats
    distinct = _chroma_distance(m1, c1, m2, c2) >= CHROMA_DISTINCT
    gap = m1[2] - m2[2]
    classes = np.zeros(means.shape[0], dtype=np.int64)
    classes[cores[0]] = 1
    classes[cores[1]] = 2
    brightest = max(m1[2], m2[2])
    deep: list[int] = []
    for k in range(means.shape[0]):
        if k in cores[0] or k in cores[1] or flat[k]:
            continue
        d = [_chroma_distance(means[k], covs[k], m, c) for m, c in core_stats]
        if distinct:
            near = int(np.argmin(d))
        else:
            near = int(np.argmin([abs(means[k][2] - m[2]) for m, _ in core_stats]))
        m_near = core_stats[near][0]
        same_hue = d[near] <= CHROMA_DISTINCT
        # one hue for both colours: a component nearer the lighter core in brightness is
        # that colour's shading down to its light floor, halfway to the darker core, bin by
        # bin (the fit places a component of its rims and of blends with the darker colour
        # a little above or below any share of the gap, from one start or another: twin
        # white beads' such component 1.08 or 1.12 below their core, and a third of the gap,
        # 1.09, counted it whole or not at all: fraction_a +0.078 or 0.000); the darker
        # colour's shading below its core is its dark floor's
        shade = SHADE_RANGE
        if not distinct and m_near[2] == brightest and means[k][2] < brightest:
            shade = np.inf
        if same_hue and abs(means[k][2] - m_near[2]) <= shade:
            classes[k] = near + 1
        elif same_hue and means[k][2] > brightest and m_near[2] == brightest or (
                distinct and same_hue and means[k][2] > brightest):
            classes[k] = near + 1
        elif same_hue and not distinct and means[k][2] < m_near[2]:
            deep.append(k)   # below the darker core: its own once its dark floor cuts it
    lit1 = _lit_colour(means, weights, [k for k in range(len(classes)) if classes[k] == 1])
    lit2 = _lit_colour(means, weights, [k for k in range(len(classes)) if classes[k] == 2])
    floors = None
    dark = None
    light = None
    if not distinct:
        kd = k1 if means[k1][2] < means[k2][2] else k2
        kb = k2 if kd == k1 else k1
        # the darker colour's lit brightness: its components' summed density climbed from
        # its core towards brighter, whichever way the fit split it
        own = np.flatnonzero(classes == classes[kd])
        wd, wb = _density_crest(means, covs, weights, own, means[kd][2]), means[kb][2]
        light = (int(classes[kb]), float(0.5 * (wd + wb)))
    if distinct:
        floors = _shade_floors(x, means, covs, weights, classes, k1, k2, flat)
        kd = k1 if means[k1][2] < means[k2][2] else k2
        if abs(gap) >= DARK_GAP:
            # a dark colour (black beside cream): the lighter colour's shadowed layer behind
            # is as dark as its shading, so its dim pixels need a dark bead's disc
            dark = (int(classes[kd]), float(floors[int(classes[kd]) - 1]), float(means[kd][2]))
    elif x is not None:
        below = x[x[:, 2] < 0.5 * (wd + wb), 2]
        t = _minimum_error_threshold(below, wd - 3.0, wd + 0.5 * SHADE_RANGE)
        if t is not None and t < wd:
            # the fit splits a dark colour over one to three components (lit faces; rims
            # together with the layer behind as dark), differently from seed to seed (twin
            # black beads: one component at -3.81 and one of rims and the layer behind at
            # -4.53, 0.72 below, or a narrow lit one at -3.77 and a broad one at -4.21
            # holding both: the heavier broad one, as the core, put the lit-face threshold
            # 0.4 low, I_s -0.024), but the crest of its components' density above its core
            # (``wd``) and the weighted mean of its components together with those below
            # within chaining reach (:func:`_colour_clusters`) hold still: few of its bead
            # pixels lie more than its shading's range below that mean (blurred rims: the
            # painter's black loses up to 0.008 of fraction_a), the layer behind and voids
            # do, and a floor deeper than that let their pixels beside a dark bead count as
            # its rim (twin.render's white beads behind, 12 % bright, beside black ones).
            # Every component below its core is the colour's down to that floor, bin by bin
            # (the painter's noisy black: its main body 0.61 below a lit component, just past
            # SHADE_RANGE, was neither: fraction_a -0.122)
            sd_w = np.sqrt(covs[:, 2, 2])
            near = [k for k in deep if means[kd][2] - means[k][2]
                    < max(SHADE_RANGE, 2.0 * min(sd_w[k], sd_w[kd]))]
            body = [*own, *near]
            mean_d = float(np.average(means[body, 2], weights=weights[body]))
            dark = (int(classes[kd]), max(float(t), mean_d - SHADE_RANGE), float(wd))
            classes[deep] = classes[kd]
    core_pair = (k1, k2) if distinct else None
    if colors is not None and not _match_pinned(lit1, lit2, *colors):
        classes = np.where(classes == 0, 0, 3 - classes)
        lit1, lit2 = lit2, lit1
        floors = None if floors is None else floors[::-1]
        core_pair = None if core_pair is None else core_pair[::-1]
        dark = None if dark is None else (3 - dark[0], dark[1], dark[2])
        light = None if light is None else (3 - light[0], light[1])
    return (classes, _hex(lit1), _hex(lit2), (None if floors is None else tuple(floors)),
            core_pair, dark, light)


def _density_crest(means, covs, weights, members, start, step=0.01) -> float:
    """Where the members' summed brightness density (``w``) stops rising, climbed from
    ``start`` towards brighter on a ``step`` grid [log brightness]."""
    members = np.asarray(members, dtype=np.int64)
    mu = means[members, 2]
    sd = np.sqrt(covs[members, 2, 2])
    grid = np.arange(start, max(start, (mu + 4 * sd).max()) + step, step)
    density = (weights[members] / sd * np.exp(-0.5 * ((grid[:, None] - mu) / sd) ** 2)).sum(1)
    rise = np.flatnonzero(np.diff(density) <= 0)
    return float(grid[rise[0] if rise.size else -1])


def _histogram(values, weights, lo, step, n_bins) -> NDArray[np.float64]:
    """Summed ``weights`` (None: 1 each) of ``values`` per bin ``[lo + j step, lo + (j + 1)
    step)``, ``j < n_bins`` (as ``bincount`` of ``floor((values - lo) / step)``, Numba)."""
    from .gmm import histogram

    out = np.zeros(n_bins)
    histogram(np.ascontiguousarray(values, dtype=np.float64),
              None if weights is None else np.ascontiguousarray(weights, dtype=np.float64),
              float(lo), float(step), out)
    return out


def _minimum_error_threshold(values, lo, hi, step=0.02, weights=None) -> float | None:
    """Kittler-Illingworth minimum-error threshold of ``values`` within [lo, hi].

    Models the histogram (each value counting ``weights``, default 1) as two Gaussians split
    at T and picks the T that minimises ``P1 ln s1 + P2 ln s2 - P1 ln P1 - P2 ln P2`` (the
    Bayes error of that model).
    J. Kittler and J. Illingworth, Pattern Recognition 19, 41 (1986).
    """
    from .gmm import kittler_pick, kittler_terms

    edges = np.arange(lo, hi + step, step)
    h = _histogram(values, weights, lo, step, edges.size - 1)   # numpy.histogram's bins
    total = h.sum()
    if total < 50:
        return None
    c = 0.5 * (edges[1:] + edges[:-1])
    hc = h * c
    hcc = hc * c
    # per split: each side's variance (plus the bin's) and share, where both sides hold a
    # real population (>= 5 %: a lone tail has a tiny variance and would win the criterion
    # without being a class)
    terms = np.empty((4, h.size - 1))
    ok = np.empty(h.size - 1, dtype=np.bool_)
    if not kittler_terms(h, hc, hcc, total, hc.sum(), hcc.sum(), step, terms, ok):
        return None
    return float(edges[1 + kittler_pick(terms, np.log(terms), ok)])


def _single_colour(means, covs, weights, core, colors, flat):
    """Classes when the beads have one colour only (the second cloud is its own shadow).

    The colour is A unless nominal colours are given and it is nearer B's.
    """
    w = weights[core] / weights[core].sum()
    m = (w[:, None] * means[core]).sum(axis=0)
    c = sum(wi * covs[k] for wi, k in zip(w, core))
    label = 1
    lit = _lit_colour(means, weights, list(core))
    if colors is not None:
        def dist(nominal):
            return float(np.sum((np.log(_srgb_to_linear(lit) + EPS)
                                 - np.log(_srgb_to_linear(nominal) + EPS)) ** 2))
        label = 1 if dist(colors[0]) <= dist(colors[1]) else 2
    classes = np.zeros(means.shape[0], dtype=np.int64)
    for k in range(means.shape[0]):
        same_hue = _chroma_distance(means[k], covs[k], m, c) <= CHROMA_DISTINCT
        if k in core or (same_hue and not flat[k] and means[k][2] >= m[2] - SHADE_RANGE):
            classes[k] = label
    hexes = [_hex(lit), "#000000"] if label == 1 else ["#000000", _hex(lit)]
    return classes, hexes[0], hexes[1], None, None, None, None


def _shade_floors(x, means, covs, weights, classes, k1, k2, flat) -> list[float]:
    """Per bead hue, the log brightness that splits its lit beads from the shadow.

    The samples of each hue (the nearer core in chromaticity, pooled core covariance) are
    split in ``w`` where a darker population begins, of either kind, whichever lies higher,
    and never deeper than ``core - FLOOR_DEPTH`` (a lit bead's rim, lit by the ambient share
    alone: deeper is shadow, or a blend of a void with the bead beside it):

    - one with a mode of its own below the colour's shading (voids, and their blurred or
      compressed blends with the bead edges beside them): the trough between the two
      (:func:`_density_valley`), where the fewest pixels change side;
    - one that overlaps the shading without a trough (the layer behind in shadow, whose
      brightness spreads over a range): the minimum-error threshold over [core - 3,
      core + 1] (Kittler-Illingworth), each sample counting by its chance of not being a flat
      surface (the neither components of ``flat``: voids, the backdrop, whose pixels the
      look-up table gives to neither anyway, :func:`_flat_surfaces_neither`). A flat surface
      is one brightness, a narrow spike; beside one the two-Gaussian model pays less for
      moving the colour's skewed lower tail (its rims) into the dark class than it gains from
      the colour's narrower spread, and cut into the rims: in ``twin.render``'s photographs
      (grey voids 1.75 below a blue core, its rims down to 1.3) 0.9-1.2 below the core, 1-5 %
      of blue lost.
    """
    from .gmm import nearer_first

    pooled = np.linalg.inv(0.5 * (covs[k1, :2, :2] + covs[k2, :2, :2]))
    near_1 = np.empty(x.shape[0], dtype=np.bool_)
    nearer_first(x, np.ascontiguousarray(means[[k1, k2], :2]), pooled, near_1)
    side = np.where(near_1, classes[k1], classes[k2])
    surfaces = flat & (classes == 0)
    solid = None    # every sample counts 1
    if surfaces.any():
        log_r, _ = _log_resp(x, means, covs, weights)
        solid = np.clip(1.0 - np.exp(log_r[:, surfaces]).sum(axis=1), 0.0, 1.0)
    floors = []
    for label, k in ((1, k1 if classes[k1] == 1 else k2), (2, k2 if classes[k2] == 2 else k1)):
        lo = means[k, 2] - 3.0
        mine = side == label
        values = x[:, 2][mine]
        deepest = means[k, 2] - FLOOR_DEPTH
        t = _minimum_error_threshold(values, lo, means[k, 2] + 1.0,
                                     weights=None if solid is None else solid[mine])
        trough = _density_valley(values, deepest, means[k, 2] - 0.5 * SHADE_RANGE)
        floors.append(float(max(deepest, -np.inf if t is None else t,
                                -np.inf if trough is None else trough)))
    return floors


VALLEY_SMOOTH = 0.1   # smoothing of a brightness histogram before its trough is sought [-]
                      # (about the look-up table's w bin, 9 / 96)


@functools.lru_cache(maxsize=4)
def _valley_kernel(step: float) -> NDArray[np.float64]:
    """Normalised Gaussian of ``VALLEY_SMOOTH`` sampled every ``step`` over +-3 of it."""
    half = int(math.ceil(3.0 * VALLEY_SMOOTH / step))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) * step / VALLEY_SMOOTH) ** 2)
    kernel = kernel / kernel.sum()
    kernel.setflags(write=False)
    return kernel


def _density_valley(values, lo, hi, step=0.02) -> float | None:
    """Brightness in [lo, hi] where the density of ``values`` is least (None: < 50 values).

    The histogram (``step`` bins) is smoothed by a Gaussian of ``VALLEY_SMOOTH`` (sampling
    noise; the classification table cannot resolve finer), over a range widened by three of
    them so the ends are smoothed alike.
    """
    from .gmm import lowest_bin

    if np.count_nonzero(values >= lo) < 50:
        return None
    pad = 3.0 * VALLEY_SMOOTH
    edges = np.arange(lo - pad, hi + pad + step, step)
    hist = _histogram(values, None, edges[0], step, edges.size - 1)
    smooth = np.convolve(hist, _valley_kernel(step), mode="same")
    j = lowest_bin(smooth, edges, lo, hi)   # ties: the brightest
    return None if j < 0 else float(0.5 * (edges[j + 1] + edges[j]))


# --------------------------------------------------------------------------- public
def fit_samples(samples: list[_Sample], *, colors=None, seed: int = 0) -> ColourModel:
    """Fit a model to tube-region samples of one or more images (A/B not yet by size)."""
    nominal = parse_colors(colors)
    means, covs, weights, x = _fit_mixture(samples, seed=seed)
    classes, hex_a, hex_b, floors, cores, dark, light = _label_components(
        means, covs, weights, nominal, x)
    return ColourModel.from_arrays(means, covs, weights, classes, colour_a=hex_a,
                                   colour_b=hex_b, pinned=nominal is not None,
                                   shade_floor=floors, cores=cores, dark_floor=dark,
                                   light_floor=light)


CALIBRATION_RESTARTS = 5     # mixture fits of a calibration, from consecutive seeds [-]
CONSENSUS_GRID = (8, 40)     # cells (rows, columns) the fits' bead counts are compared in
CONSENSUS_PITCH = 2          # counting lattice of that comparison [px]


def calibrate(images: Sequence, *, colors=None, roi=None, scale: float = 1.0,
              seed: int = 0, restarts: int = CALIBRATION_RESTARTS) -> ColourModel:
    """Fit one colour model to one or several photographs (e.g. a whole time series).

    Parameters
    ----------
    images : sequence of ndarray (H, W, 3) or paths
        Photographs of the same experiment (a single image or path is accepted too).
    colors : (str, str) or str, optional
        Nominal ``#RRGGBB`` colours of A (small beads) and B; they decide which colour is
        which. Without them A is the colour of the smaller beads.
    roi : (x0, y0, x1, y1), optional
        Tube interior box (the same for every image); detected per image when None.
    scale : float
        Analyse the images resized by this factor, in (0, 1].
    seed : int
        Seed of the first mixture initialisation (restart ``i`` uses ``seed + i``).
    restarts : int
        Mixture fits from different initialisations; the most typical one is kept
        (:func:`calibrate_prepared`).

    Returns
    -------
    ColourModel
    """
    from .measure import _prepare

    if isinstance(images, (str, os.PathLike, np.ndarray)):
        images = [images]
    if len(images) == 0:
        raise RockrotateError("calibrate needs at least one image")
    prepared = [_prepare(img, roi=roi, scale=scale) for img in images]
    return calibrate_prepared(prepared, colors=colors, seed=seed, restarts=restarts)


def calibrate_prepared(prepared, *, colors=None, seed: int = 0,
                       restarts: int = CALIBRATION_RESTARTS) -> ColourModel:
    """:func:`calibrate` on images already loaded and located (``measure._prepare``).

    The mixture fit is a local optimum of a non-convex likelihood, and the labelling rules
    that follow it are discrete: from some initialisations a dark cluster (voids chained with
    the shadowed layer behind) outweighs a bead colour's lit faces and is taken for that
    colour, which then counts 10-15 % too many pixels (the twin's periodic closed loop: 2 to 5
    fits in 8). The likelihood does not tell such a fit apart (it is often higher), so the mixture
    is fitted ``restarts`` times from seeds ``seed, seed + 1, ...`` and the medoid is kept:
    the fit whose per-cell bead counts on the sampled images (:func:`_consensus_counts`)
    differ least in total from the other fits' (a fit that only a minority of restarts
    reaches is never the medoid of a majority that agree). The sampled images' fields are
    refitted per fit, as a measurement refits them; ``prepared`` is not modified.
    """
    from dataclasses import replace

    from .measure import _size_ab

    if restarts < 1:
        raise RockrotateError(f"calibrate: restarts must be >= 1, got {restarts!r}")
    fits, first_error = [], None
    for i in range(restarts):
        samples = [_Sample(feat=p.sample.feat, design=p.sample.design,
                           coef=np.zeros_like(p.sample.coef)) for p in prepared]
        try:
            fits.append((fit_samples(samples, colors=colors, seed=seed + i), samples))
        except (RockrotateError, ArithmeticError, np.linalg.LinAlgError) as error:
            first_error = first_error or error   # an initialisation that lost the fit
    if not fits:
        raise first_error
    model, samples = fits[_medoid([m for m, _ in fits], prepared, pinned=colors is not None)]
    if colors is None:
        # the size check classifies its windows under each image's field from this fit
        model = _size_ab(model, [replace(p, sample=s)
                                 for p, s in zip(prepared, samples)])
    return model


def _consensus_counts(model: ColourModel, prepared) -> list[NDArray]:
    """Bead pixels (2, rows, cols) of colour 1 and 2 per ``CONSENSUS_GRID`` cell of each
    prepared image, classified as a measurement does (its own field, the kernel's rules)."""
    from .measure import classify_tube_frame

    out = []
    for p in prepared:
        grid = (min(CONSENSUS_GRID[0], p.tube.height_px), min(CONSENSUS_GRID[1], p.tube.length_px))
        a, b, _ = classify_tube_frame(p.rgb, p.tube, model, fit_field(model, p.sample),
                                      grid=grid, order=p.order, pitch=CONSENSUS_PITCH)
        out.append(np.stack([a, b]).astype(np.float64))
    return out


def _medoid(models: list[ColourModel], prepared, *, pinned: bool) -> int:
    """Index of the model whose cell counts (:func:`_consensus_counts`) differ least in total
    from the others': per image the L1 difference of the counts over the image's mean bead
    pixels, averaged over the images; colours 1 and 2 compared either way round unless
    ``pinned`` (before the size check a fit's colour numbering is arbitrary). Ties: the
    first."""
    if len(models) == 1:
        return 0
    counts = [_consensus_counts(m, prepared) for m in models]
    scale = np.array([max(np.mean([c[i].sum() for c in counts]), 1.0)
                      for i in range(len(prepared))])

    def distance(c1, c2, swap):
        return float(np.mean([np.abs(x - (y[::-1] if swap else y)).sum() / s
                              for x, y, s in zip(c1, c2, scale)]))

    n = len(models)
    d = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            d[i, j] = d[j, i] = min(distance(counts[i], counts[j], False),
                                    np.inf if pinned else distance(counts[i], counts[j], True))
    return int(np.argmin(d.sum(axis=1)))
