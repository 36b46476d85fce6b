"""Painted experiment folders for the pipeline tests, made by sample_data's generator."""
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sample_data" / "exp-3-5mm-46cm"


def generator():
    """The module ``sample_data/make_painted_sample.py`` (not a package, loaded by path)."""
    spec = importlib.util.spec_from_file_location(
        "make_painted_sample", ROOT / "sample_data" / "make_painted_sample.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: Small photographs keep painting and measuring fast, inside the measurement's working
#: range (beads >= 4 px in radius, tube >= 120 px high): 480 x 120 px tube, radii 4.2 / 7 px
#: (size ratio 0.6), 8 steps per series relaxing with a 0.7-step time constant, so that
#: each series has a plateau of >= 4 steps.
TINY = dict(steps=8, length_px=480, height_px=120, small_radius_px=4.2, large_radius_px=7.0,
            tau=0.7)


def paint(folder, case, *, seed, **kwargs):
    return generator().write_painted_experiment(folder, case=case, seed=seed,
                                                **{**TINY, **kwargs})
