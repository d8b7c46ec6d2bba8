"""Shared fixtures: short demonstrations so the skill tests stay fast."""
import pytest

from geo_dmp_ros.experiments.chamfer import make_chamfer_demo


@pytest.fixture(scope="session")
def chamfer_short():
    """A faster (60 mm/s) chamfer demonstration at 1 kHz with rests: (noisy, clean)."""
    return make_chamfer_demo(mean_speed=0.06, rest_s=0.4)


@pytest.fixture(scope="session")
def chamfer_clean_short():
    """The same without sensor noise."""
    return make_chamfer_demo(mean_speed=0.06, rest_s=0.4, noise_p=0.0, noise_deg=0.0, noise_f=0.0)[0]
