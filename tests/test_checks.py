"""One home per helper and constant: the setting checks (rlbam.files.checks), the angle wrap, the
oversight thresholds and the tracker defaults that rlbam run, the ROS node, bag2jsonl and
validation all start from."""

import inspect
import math

import numpy as np
import pytest

from rlbam.files.checks import check_bool, check_int, check_number, is_int, is_number
from rlbam.world.scene import wrap_deg, wrap_deg_mod

# ------------------------------------------------------------------------------ the checks


@pytest.mark.parametrize("call, message", [
    (lambda: check_int("seed", -1, 0), "seed: must be an integer >= 0 (got -1)"),
    (lambda: check_int("slot", 7, 1, 6), "slot: must be an integer 1..6 (got 7)"),
    (lambda: check_int("episodes", 2.0, 1), "episodes: must be an integer >= 1 (got 2.0)"),
    (lambda: check_number("rate_hz", 0, 0.0, lo_open=True, finite=True), "rate_hz: must be a finite number > 0 (got 0)"),
    (lambda: check_number("scan_amplitude_deg", 181.5, 0.0, 180.0), "scan_amplitude_deg: must be a number in [0, 180] (got 181.5)"),
    (lambda: check_number("test_fraction", 1.0, 0.0, 1.0, lo_open=True, hi_open=True), "test_fraction: must be a number in (0, 1) (got 1.0)"),
    (lambda: check_number("decay", "fast"), "decay: must be a number (got 'fast')"),
    (lambda: check_bool("literal", 1), "literal: must be true or false (got 1)"),
    (lambda: check_int("n_persons", 9, 1, 6, expected="an integer 1..6 for multiparty"),
     "n_persons: must be an integer 1..6 for multiparty (got 9)"),
])
def test_a_refused_setting_names_the_field_and_the_value(call, message):
    with pytest.raises(ValueError) as info:
        call()
    assert str(info.value) == message


@pytest.mark.parametrize("flag", [True, False])
def test_a_bool_is_never_a_number(flag):
    assert not is_int(flag) and not is_number(flag) and not is_int(flag, numpy=True) and not is_number(flag, numpy=True)
    with pytest.raises(ValueError, match=f"^seed: .*got {flag}"):
        check_int("seed", flag, 0)
    with pytest.raises(ValueError, match=f"^min_margin: .*got {flag}"):
        check_number("min_margin", flag, 0.0)
    assert check_bool("enabled", flag) is flag


def test_nan_and_infinity_are_numbers_only_where_allowed():
    assert check_number("switch_margin", math.inf, 0.0) == math.inf  # "never" is a margin
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="^min_margin: must be a finite number >= 0"):
            check_number("min_margin", bad, 0.0, finite=True)
    with pytest.raises(ValueError, match="^position_alpha"):
        check_number("position_alpha", math.nan, 0.0, 1.0, lo_open=True)  # NaN is in no interval


def test_numpy_scalars_only_where_asked_for():
    """A setting written to JSON as given must be a Python int; one read from an array may be numpy's."""
    assert check_int("seed", np.int64(3), 0, numpy=True) == 3
    with pytest.raises(ValueError, match="^tau: must be an integer >= 0"):
        check_int("tau", np.int64(3), 0)
    assert check_number("miss_rate", np.float32(0.5), 0.0, 1.0, numpy=True) == 0.5
    assert check_int("window", 5, 1) == 5 and check_number("start", 1, 0.0, 1.0) == 1


def test_the_configs_refuse_a_bool_for_a_number():
    """What users rely on: ``confirm_ticks = true`` in a config is an error, not 1."""
    from rlbam.learning.exploration import ExplorationConfig
    from rlbam.runtime.core import CoreConfig
    from rlbam.runtime.ros.scene import TrackerConfig
    from rlbam.runtime.stability import StabilityConfig

    for make, field in ((lambda: StabilityConfig(confirm_ticks=True), "confirm_ticks"),
                        (lambda: CoreConfig(scan_period_s=True), "scan_period_s"),
                        (lambda: TrackerConfig(entering_s=True), "entering_s"),
                        (lambda: ExplorationConfig(tau=True), "tau")):
        with pytest.raises(ValueError, match=f"^{field}: .*got True"):
            make()


# ------------------------------------------------------------------------------ the angle wrap


def test_wrap_deg_keeps_an_angle_in_range_exactly_and_wraps_the_rest():
    assert wrap_deg(0.1) == 0.1 and wrap_deg(-180.0) == -180.0
    assert wrap_deg(180.0) == -180.0 and wrap_deg(190.5) == -169.5 and wrap_deg(-540.25) == 179.75
    for a in (200.0, -181.0, 725.3, 1e6 + 0.1):
        assert wrap_deg(a) == wrap_deg_mod(a) and -180.0 <= wrap_deg(a) < 180.0


def test_wrap_deg_mod_is_the_same_for_a_float_and_an_array():
    """The simulator wraps arrays of theta, its scripts and the env wrap floats: one expression."""
    values = np.random.default_rng(0).uniform(-1000.0, 1000.0, 500)
    arr = wrap_deg_mod(values)
    assert np.array_equal(arr, [wrap_deg_mod(float(v)) for v in values])
    assert arr.min() >= -180.0 and arr.max() < 180.0
    assert wrap_deg_mod(0.1) != 0.1  # modular arithmetic rounds: only wrap_deg keeps it exactly


# ------------------------------------------------------------------------------ one home per default


def _option_default(command, name):
    return inspect.signature(command).parameters[name].default.default


def test_every_oversight_default_is_the_papers_threshold():
    from rlbam.cli.robot import run_command, validate_command
    from rlbam.runtime.core import CoreConfig
    from rlbam.runtime.decision import MIN_CONFIDENCE, MIN_MARGIN, OversightConfig
    from rlbam.runtime.loop import RuntimeConfig
    from rlbam.runtime.ros.options import PARAM_DEFAULTS
    from rlbam.validation.protocol import ValidationConfig

    assert (MIN_CONFIDENCE, MIN_MARGIN) == (0.60, 1.5)  # paper Sec. VI.C
    for config in (OversightConfig(), CoreConfig(), RuntimeConfig(), ValidationConfig()):
        assert (config.min_confidence, config.min_margin) == (MIN_CONFIDENCE, MIN_MARGIN), config
    assert (PARAM_DEFAULTS["min_confidence"], PARAM_DEFAULTS["min_margin"]) == (MIN_CONFIDENCE, MIN_MARGIN)
    for command in (run_command, validate_command):
        assert (_option_default(command, "min_confidence"), _option_default(command, "min_margin")) == (MIN_CONFIDENCE, MIN_MARGIN)


def test_the_node_bag2jsonl_and_run_start_from_the_runtimes_defaults():
    from rlbam.cli.robot import run_command
    from rlbam.runtime.core import CoreConfig
    from rlbam.runtime.loop import RuntimeConfig
    from rlbam.runtime.ros.bag import build_parser as bag_parser
    from rlbam.runtime.ros.options import PARAM_DEFAULTS, build_parser, core_config, resolve_options
    from rlbam.runtime.ros.scene import TrackerConfig
    from rlbam.runtime.stability import CueFilterConfig, StabilityConfig
    from rlbam.world.saliency import RATE_HZ

    tracker = TrackerConfig()
    bag = bag_parser().parse_args(["x.bag"])
    for option, field in (("entering_s", "entering_s"), ("leaving_s", "leaving_s"), ("cue_timeout_s", "cue_timeout_s"),
                          ("leaving_speed", "leaving_speed_mps"), ("rate", "rate_hz")):
        assert PARAM_DEFAULTS[option] == getattr(bag, option) == getattr(tracker, field), option
    assert RuntimeConfig().rate_hz == _option_default(run_command, "rate") == tracker.rate_hz == RATE_HZ == 30.0
    node = core_config(resolve_options(build_parser().parse_args(["--policy", "p"])))
    assert node == CoreConfig() == RuntimeConfig().core
    stability, cue_filter = StabilityConfig(), CueFilterConfig()
    for name, value in (("stale_after", CoreConfig.stale_after_s), ("scan_period", CoreConfig.scan_period_s),
                        ("scan_amplitude", CoreConfig.scan_amplitude_deg), ("dwell", stability.min_dwell_s),
                        ("confirm_ticks", stability.confirm_ticks), ("switch_margin", stability.switch_margin),
                        ("cut_window", stability.cut_window_s), ("confirm_frames", cue_filter.confirm_frames),
                        ("smoothing", cue_filter.position_alpha), ("coast_frames", cue_filter.coast_frames)):
        assert _option_default(run_command, name) == value, name
