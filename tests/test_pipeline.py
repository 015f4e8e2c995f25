"""fit_task end to end on synthetic demonstrations with known geometry."""

import numpy as np
import pytest

from contactlearn import FitError
from contactlearn.geometry import transform_points
from contactlearn.pipeline import fit_task
from contactlearn.synthetic import cable_demo, rake_demo


def test_cable_pivots_recovered_from_two_demos():
    demos = [cable_demo(seed=s).demo for s in (0, 1)]
    model = fit_task(demos, modes="auto", constraints="auto").model
    assert [m.constraint_type for m in model.modes] == ["free", "radius", "radius"]
    assert model.pose_kind == "position"
    assert model.monitor == {"force_threshold": 6.0, "window": 8}  # the paper's cable rule
    truth = cable_demo(seed=0).truth
    for mode, true in zip(model.modes[1:], truth[1:], strict=True):
        assert np.linalg.norm(mode.params["center"] - true["center"]) < 0.01  # 1 cm
        assert abs(float(mode.params["radius"]) - float(true["radius"])) < 0.01


def test_rake_plane_and_hinge_recovered():
    synthetic = rake_demo(seed=0)
    model = fit_task([synthetic.demo], modes=3, constraints="auto").model
    assert [m.constraint_type for m in model.modes] == ["free", "line_on_plane", "hinge"]
    assert model.monitor == {"force_threshold": 1.4, "window": 6}  # a surface: not the cable's 6 N
    normal = model.modes[1].params["normal"] * np.sign(model.modes[1].params["normal"][2])
    angle = np.degrees(np.arccos(np.clip(normal @ synthetic.truth[1]["normal"], -1, 1)))
    assert angle < 1.0


def test_known_radius_is_kept():
    demos = [cable_demo(seed=0).demo]
    model = fit_task(
        demos, modes=3, constraints=["free", "radius", "radius"], known={1: {"radius": 0.3}}
    ).model
    assert float(model.modes[1].params["radius"]) == pytest.approx(0.3)
    assert "radius" not in model.modes[1].fit["covariance"]


def test_use_labels_segments_by_the_stored_labels():
    synthetic = cable_demo(seed=2)
    result = fit_task([synthetic.demo], use_labels=True, constraints=["free", "radius", "radius"])
    assert np.array_equal(result.demos[0].segmentation.labels, synthetic.demo.labels)


def test_errors():
    demo = cable_demo(seed=0).demo
    with pytest.raises(FitError, match="3 types given for 2 modes"):
        fit_task([demo], modes=2, constraints=["free", "radius", "radius"])
    with pytest.raises(FitError, match="mode 5 does not exist"):
        fit_task([demo], modes=3, constraints=["free", "radius", "radius"], known={5: {"radius": 1}})
    with pytest.raises(FitError, match="a 'free' constraint has no parameter 'radius'"):
        fit_task([demo], modes=3, constraints=["free", "radius", "radius"], known={0: {"radius": 1}})
    with pytest.raises(FitError, match="same keypoints"):
        fit_task([demo, rake_demo(seed=0).demo])
    labels = np.repeat([0, 1, 2], [200, 245, 5])
    short = type(demo)(demo.t, demo.keypoints, labels, "short-mode")
    with pytest.raises(FitError, match=r"mode 2 has 5 frames \(short-mode: 5\), expected at least 10"):
        fit_task([short], constraints=["free", "radius", "radius"], use_labels=True)


def test_rake_demos_share_one_object_frame_when_pooled():
    """Each demo alone would pick its own reference frame; pooled, they must share one."""
    demos = [rake_demo(seed=s, hinge=False).demo for s in (0, 1)]
    result = fit_task(demos, constraints=["free", "line_on_plane"], use_labels=True)
    assert np.array_equal(result.demos[0].poses.reference, result.demos[1].poses.reference)
    second = result.demos[1]
    mapped = transform_points(second.poses.poses[:, None], second.poses.reference)
    observed = second.demo.keypoints[second.poses.kept]
    assert np.abs(mapped - observed).max() < 0.004  # the common frame still explains the keypoints
    assert result.fits[1].rms < 0.003  # one edge on one plane explains both demos


@pytest.mark.parametrize("seed", [2, 3, 5])
def test_a_smooth_free_approach_is_not_split_off_as_a_contact(seed):
    """Seeds whose last ~3 s of free motion a line on a plane explains within the tolerance: the
    count penalty in a third of the pose's 6 DOFs keeps them free (in one DOF it split them)."""
    synthetic = rake_demo(seed=seed)
    result = fit_task([synthetic.demo])
    assert [fit.type for fit in result.fits] == ["free", "line_on_plane", "hinge"]
    labels = result.demos[0].segmentation.labels
    assert np.mean(labels == synthetic.demo.labels[result.demos[0].poses.kept]) > 0.9


def test_takes_whose_radii_differ_pool_to_a_radius():
    """Three takes with radii 1 cm apart: one radius for all misses by 8 mm and was 'free';
    each take's own radius about the shared pivot predicts the held-out frames."""
    takes = [cable_demo(radii=(0.28 + d,), seed=s) for s, d in enumerate((-0.01, 0.0, 0.01))]
    result = fit_task([take.demo for take in takes])
    assert [fit.type for fit in result.fits] == ["free", "radius"]
    np.testing.assert_allclose(result.fits[1].per_demo["radius"], [0.27, 0.28, 0.29], atol=0.003)
    assert np.linalg.norm(result.fits[1].params["center"] - takes[0].truth[1]["center"]) < 0.005
    assert result.model.modes[1].fit["per_demo"]["radius"] == pytest.approx(result.fits[1].per_demo["radius"])
