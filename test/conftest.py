"""Shared fixtures: short demonstrations so the skill tests stay fast."""
import pytest

from geo_dmp_ros.core.craftsman import CHAMFER_EXPERIMENT_STYLE, chamfer_demonstration

#: The chamfer experiment's craftsman, faster and with shorter rests: a short demonstration.
SHORT_CHAMFER = CHAMFER_EXPERIMENT_STYLE.replace(feed_speed=(0.06, 0.06), rest=0.4)


@pytest.fixture(scope="session")
def chamfer_short():
    """A faster (60 mm/s) chamfer demonstration at 1 kHz with rests: (noisy, clean)."""
    return chamfer_demonstration(style=SHORT_CHAMFER)


@pytest.fixture(scope="session")
def chamfer_clean_short():
    """The same without sensor noise."""
    return chamfer_demonstration(style=SHORT_CHAMFER.noise_free())[0]
