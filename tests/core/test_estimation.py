"""The estimator interface (core/estimation.py): the CoastingEstimator satisfies it, the
factory builds only kinds that exist (cv, ekf), ``estimator.kind`` refuses the others (as the CLI
says it: exit 2, one line), and the per-vehicle-sample call fuses a sample's velocity while the pose
is lost."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mocapnav.cli import main
from mocapnav.config import Config, load_config
from mocapnav.core.estimation import ESTIMATOR_KINDS, StateEstimator, make_estimator
from mocapnav.core.estimator import CoastingEstimator, EstimatorParams
from mocapnav.core.types import VehicleSample
from mocapnav.errors import ConfigError

from helpers import write_file

GOOD = "name: t\nwaypoints:\n  - {x_m: 1.0, y_m: 0.0, z_m: 1.0, hold_s: 1.0}\n"


def test_the_constant_velocity_filter_is_a_state_estimator() -> None:
    est: StateEstimator = CoastingEstimator(EstimatorParams())   # mypy checks the members
    assert isinstance(est, StateEstimator)
    for member in ("measurement", "vehicle_sample", "poll", "seconds_since_measurement",
                   "initialized", "coasted_outputs"):
        assert hasattr(est, member), member


def test_something_without_the_calls_is_not_one() -> None:
    class PoseOnly:
        initialized = True
        coasted_outputs = 0

        def measurement(self, t_s, z):  # noqa: ANN001, ANN201
            return None

    assert not isinstance(PoseOnly(), StateEstimator)


def test_the_factory_builds_only_the_kinds_that_exist() -> None:
    assert ESTIMATOR_KINDS == ("cv", "ekf")
    assert isinstance(make_estimator("cv", EstimatorParams()), CoastingEstimator)
    assert isinstance(make_estimator("ekf", EstimatorParams()), StateEstimator)
    with pytest.raises(ValueError, match="expected one of cv, ekf, got 'ukf'"):
        make_estimator("ukf", EstimatorParams())


def test_the_config_kind_defaults_to_cv_and_refuses_others(tmp_path: Path) -> None:
    assert Config().estimator.kind == "cv"
    for kind in ESTIMATOR_KINDS:
        ok = write_file(tmp_path, "ok.yaml", f"estimator: {{kind: {kind}}}\n")
        assert load_config(ok).estimator.kind == kind
    bad = write_file(tmp_path, "bad.yaml", "estimator: {kind: ukf}\n")
    with pytest.raises(ConfigError) as e:
        load_config(bad)
    assert str(e.value) == f"{bad}: estimator.kind: expected one of cv, ekf, got 'ukf'"


def test_check_refuses_an_unknown_kind_with_exit_2(tmp_path: Path, capsys) -> None:
    cfg = write_file(tmp_path, "c.yaml", "estimator: {kind: ukf}\n")
    mission = write_file(tmp_path, "m.yaml", GOOD)
    assert main(["check", str(mission), "--config", str(cfg)]) == 2
    out, err = capsys.readouterr()
    assert err == (f"mocapnav: error: {cfg}: estimator.kind: expected one of cv, ekf, got "
                   f"'ukf'\n")
    assert out == ""


def test_a_vehicle_sample_is_fused_only_while_the_pose_is_lost() -> None:
    est = make_estimator("cv", EstimatorParams(vehicle_velocity_sigma_mps=0.05))
    yaw = math.pi / 2                    # the body's x is the world's y
    for i in range(30):                  # at rest at the origin, 120 Hz
        est.measurement(i / 120.0, (0.0, 0.0, 1.0, yaw))
    t_last = 29 / 120.0
    tracked = VehicleSample(t_last, v_b_flu_mps=(0.5, 0.0, 0.0))
    assert not est.vehicle_sample(tracked)        # the pose is there: calibrates only
    assert not est.vehicle_sample(VehicleSample(t_last + 0.5, altitude_m=1.0))  # no velocity
    for k in range(1, 11):                        # pose lost: 0.5 m/s forward = +y in the world
        assert est.vehicle_sample(VehicleSample(t_last + 0.1 + 0.01 * k,
                                                v_b_flu_mps=(0.5, 0.0, 0.0)))
    coast = est.poll(t_last + 0.3)
    assert coast is not None and coast.coasting
    assert coast.v_w_mps[1] > 0.3 and abs(coast.v_w_mps[0]) < 0.05
