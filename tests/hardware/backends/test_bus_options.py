"""The bus's tuning: checked where it is built, every refusal naming the option."""

import pytest

from gaitdeck.hardware.backends import make_backend
from gaitdeck.hardware.backends.base import BackendError
from gaitdeck.hardware.backends.bus_options import BusOptions
from gaitdeck.kinematics.profile import default_profile


@pytest.mark.parametrize("name, value", [("bus_budget_s", 0.0), ("current_every", -1), ("miss_limit", 0),
                                         ("no_reply_after_s", -0.1), ("retry_interval_s", -1.0),
                                         ("pair_tolerance_rad", 0.0), ("reply_timeout_ms", 0.0),
                                         ("step_time_limit_s", -1e-3), ("settle_tolerance_rad", 0.0),
                                         ("open_timeout_s", 0.0)])
def test_an_option_out_of_range_is_refused_by_name(name, value):
    with pytest.raises(BackendError, match=rf"^{name}: {value!r} is out of range"):
        BusOptions(**{name: value})


def test_an_unknown_option_is_refused_by_name_with_the_known_ones():
    with pytest.raises(BackendError, match=r"^miss_limt: not a bus option; the options are .*miss_limit"):
        BusOptions.of({"miss_limt": 3})


def test_keywords_override_the_mapping():
    assert BusOptions.of({"reply_timeout_ms": 10.0}, reply_timeout_ms=5.0).reply_timeout_ms == 5.0
    assert BusOptions.of() == BusOptions()


def test_the_backend_factory_passes_bus_options_and_refuses_unknown_ones():
    b = make_backend("dynamixel", default_profile(), device="/dev/null", miss_limit=5, reply_timeout_ms=7.0)
    assert (b.device, b.options.miss_limit, b.reply_timeout_ms) == ("/dev/null", 5, 7.0)
    with pytest.raises(BackendError, match="^bogus: not a bus option"):
        make_backend("dynamixel", default_profile(), device="/dev/null", bogus=1)
    with pytest.raises(BackendError, match="^bogus: not a bus option"):
        make_backend("servo-sim", default_profile(), bogus=1)
