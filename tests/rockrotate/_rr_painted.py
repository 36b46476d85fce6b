"""Painted experiment folders for the pipeline tests, made by sample_data's painter script.

``SAMPLE`` is the painted 40-photograph experiment that sample_data once shipped
(``make_painted_sample.py``, case ``mixed``, seed 46, 10 steps), painted once into a cache
folder under the system temporary directory, ``<cache>/sample_data/exp-3-5mm-46cm``, so that
``cd <cache> && rockrotate analyze sample_data/exp-3-5mm-46cm`` still works. The cache is keyed
by the painter's and the script's source, and appears atomically (painted in a private
folder, then renamed), so concurrent test sessions are safe. (sample_data/ now ships a folder
made by ``twin experiment``: see tests/test_sample_data.py.)
"""
import hashlib
import importlib.util
import os
import shutil
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "sample_data" / "make_painted_sample.py"


def generator():
    """The module ``sample_data/make_painted_sample.py`` (not a package, loaded by path)."""
    spec = importlib.util.spec_from_file_location("make_painted_sample", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def painted_sample() -> Path:
    """The painted 40-photograph mixed experiment (made once per painter version)."""
    import rockrotate.painter

    digest = hashlib.sha256(SCRIPT.read_bytes()
                            + Path(rockrotate.painter.__file__).read_bytes()).hexdigest()[:12]
    cache = Path(tempfile.gettempdir()) / f"rockrotate-painted-sample-{digest}"
    folder = cache / "sample_data" / "exp-3-5mm-46cm"
    if not cache.exists():
        work = Path(tempfile.mkdtemp(prefix=cache.name + "-", dir=cache.parent))
        generator().write_painted_experiment(work / "sample_data" / "exp-3-5mm-46cm",
                                             case="mixed", steps=10, seed=46)
        try:
            os.rename(work, cache)
        except OSError:  # another session got there first
            shutil.rmtree(work, ignore_errors=True)
    return folder


SAMPLE = painted_sample()

#: Small photographs keep painting and measuring fast, inside the measurement's working
#: range (beads >= 4 px in radius, tube >= 120 px high): 480 x 120 px tube, radii 4.2 / 7 px
#: (size ratio 0.6), 8 steps per series relaxing with a 0.7-step time constant, so that
#: each series has a plateau of >= 4 steps.
TINY = dict(steps=8, length_px=480, height_px=120, small_radius_px=4.2, large_radius_px=7.0,
            tau=0.7)


def paint(folder, case, *, seed, **kwargs):
    return generator().write_painted_experiment(folder, case=case, seed=seed,
                                                **{**TINY, **kwargs})
