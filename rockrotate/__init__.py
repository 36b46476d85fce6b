"""rockrotate: photographs of rock-and-rotate tubes -> intensity of segregation -> verdicts.

The public API is imported lazily so that ``import rockrotate`` (and the CLI's ``--help``)
stays fast; every name in ``__all__`` resolves on first use.
"""
from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "RockrotateError": "rockrotate.errors",
    "read_image": "rockrotate.io.images",
    "measure_image": "rockrotate.measure",
    "ImageMeasurement": "rockrotate.measure",
    "calibrate": "rockrotate.segment",
    "ColourModel": "rockrotate.segment",
    "intensity_of_segregation": "rockrotate.mixing",
    "lacey_index": "rockrotate.mixing",
    "analyze_experiment": "rockrotate.pipeline",
    "classify_series": "rockrotate.classify",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'rockrotate' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
