"""Type selection on synthetic modes whose true type is known."""

from __future__ import annotations

import numpy as np
import pytest
from test_fit import CENTER, pivot_poses, rake_modes, sphere_poses, wander_poses, wander_positions

from contactlearn.constraints.motion import white_noise
from contactlearn.constraints.select import (
    HOLD_SCORE,
    RESOLVE_RATIO,
    close_calls,
    select_constraint,
)
from contactlearn.errors import FitError
from contactlearn.geometry import poses_from_positions


def test_sphere_patch_selects_radius():
    fit, scores = select_constraint(sphere_poses(), pose_kind="position")
    assert fit.type == "radius"
    assert set(scores) == {"free", "radius", "point"} and scores["free"] == HOLD_SCORE
    assert scores["radius"] < 2.0 < HOLD_SCORE < scores["point"]


def test_free_wander_selects_free():
    rng = np.random.default_rng(0)
    noisy = wander_positions() + rng.normal(scale=0.001, size=(200, 3))
    fit, scores = select_constraint(poses_from_positions(noisy), pose_kind="position")
    assert fit.type == "free" and scores["radius"] > HOLD_SCORE


def test_resting_point_selects_point():
    rng = np.random.default_rng(1)
    resting = np.array([-0.2, -0.5, 0.1]) + rng.normal(scale=0.001, size=(100, 3))
    fit, _ = select_constraint(poses_from_positions(resting), pose_kind="position")
    assert fit.type == "point"
    np.testing.assert_allclose(fit.params["point"], 0.0)


def test_rake_modes_select_line_then_hinge():
    modes, reference, _ = rake_modes()
    line, scores = select_constraint(modes[1], pose_kind="pose", keypoints=reference)
    assert line.type == "line_on_plane" and scores["hinge"] > HOLD_SCORE
    hinge, _ = select_constraint(modes[2], pose_kind="pose", keypoints=reference)
    assert hinge.type == "hinge"


def test_free_se3_wander_selects_free():
    fit, _ = select_constraint(wander_poses(), pose_kind="pose", keypoints=np.eye(3) * 0.05)
    assert fit.type == "free"


def test_fixed_point_selects_point():
    poses, _, _ = pivot_poses()
    fit, _ = select_constraint(poses, pose_kind="pose", keypoints=np.eye(3) * 0.05)
    assert fit.type == "point"


def test_known_parameter_reaches_the_chosen_fit():
    fit, _ = select_constraint(sphere_poses(sweep=0.1), pose_kind="position", known={"radius": 0.29})
    assert fit.type == "radius" and float(fit.params["radius"]) == 0.29


def test_noise_estimate_is_model_free():
    rng = np.random.default_rng(2)
    clean = wander_positions(n=400)
    noisy = clean + rng.normal(scale=0.001, size=clean.shape)
    assert white_noise(noisy) == pytest.approx(0.001, rel=0.15)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"candidates": ["hinge"]}, "'hinge' needs orientations, but pose_kind is 'position'"),
        ({"candidates": ["sphere"]}, "unknown constraint type 'sphere'"),
        ({"known": {"length": 1.0}}, "no candidate type has parameter"),
        ({"pose_kind": "twist"}, "pose_kind: expected 'position' or 'pose'"),
    ],
)
def test_bad_selection_input(kwargs, message):
    args = {"pose_kind": "position", **kwargs}
    with pytest.raises(FitError, match=message):
        select_constraint(sphere_poses(), **args)


def _wobbly_sphere(amplitude, noise, sweep=0.5, seed=3):
    """A sphere patch whose radius drifts slowly by ``amplitude`` [m] (model error), white ``noise``."""
    poses = sphere_poses(noise=0.0, sweep=sweep)
    p = poses[:, :3, 3] - CENTER
    s = np.linspace(0.0, 1.0, len(p))
    drift = amplitude * np.sin(3 * np.pi * s)[:, None] * p / np.linalg.norm(p, axis=1, keepdims=True)
    rng = np.random.default_rng(seed)
    return poses_from_positions(CENTER + p + drift + rng.normal(scale=noise, size=p.shape))


def test_slow_model_error_below_tolerance_keeps_the_contact():
    poses = _wobbly_sphere(amplitude=0.0015, noise=0.0001)
    fit, scores = select_constraint(poses, pose_kind="position")
    assert fit.type == "radius" and scores["radius"] <= HOLD_SCORE
    strict, strict_scores = select_constraint(poses, pose_kind="position", tolerance=0.0)
    assert strict.type == "free" and strict_scores["radius"] > HOLD_SCORE


def test_a_resting_contact_is_not_taken_for_a_fixed_point():
    poses = _wobbly_sphere(amplitude=0.0, noise=0.00005, sweep=0.008)
    fit, scores = select_constraint(poses, pose_kind="position")
    assert scores["point"] <= HOLD_SCORE  # within the tolerance of a fixed point ...
    assert scores["point"] > RESOLVE_RATIO * scores["radius"]  # ... but resolved by the sphere
    assert fit.type == "radius"


@pytest.mark.parametrize(
    ("scores", "chosen", "expected"),
    [
        ({"free": 4.0, "radius": 4.4, "point": 9.0}, "free", [("radius", 1.1)]),  # a near contact
        ({"free": 4.0, "radius": 5.2, "point": 9.0}, "free", []),  # missed by 30 %: clear
        ({"free": 4.0, "radius": 3.8, "point": 9.0}, "radius", [("radius", 0.95)]),  # passed narrowly
        ({"free": 4.0, "radius": 2.0, "point": 9.0}, "radius", []),  # passed by half: clear
    ],
)
def test_close_calls_flag_verdicts_within_a_quarter_of_the_bar(scores, chosen, expected):
    calls = close_calls(scores, chosen)
    assert [name for name, _ in calls] == [name for name, _ in expected]
    assert np.allclose([ratio for _, ratio in calls], [ratio for _, ratio in expected])


def test_scores_below_the_measurement_noise_do_not_resolve_types():
    from contactlearn.constraints.select import _choose

    names = ["free", "radius", "point", "line_on_plane", "hinge"]
    scores = {"free": 4.0, "radius": 0.02, "point": 0.24, "line_on_plane": 0.05, "hinge": 0.19}
    assert _choose(names, scores) == "line_on_plane"  # 0.19 > 3 x 0.02 rejects the hinge ...
    assert _choose(names, scores, floor=1.0) == "hinge"  # ... unless all of it is below the noise
    assert _choose(names, {**scores, "hinge": 3.5}, floor=1.0) == "point"  # 3.5 > 3 x 1: the next tightest
