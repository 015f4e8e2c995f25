"""Keypoints -> poses: known rigid motion recovered, non-rigid frames dropped."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contactlearn.demonstration import load_demo
from contactlearn.errors import DemoFormatError
from contactlearn.geometry import transform_points
from contactlearn.keypoints import poses_from_keypoints

SHAPE = np.array([[0.0, 0.0, 0.0], [0.04, 0.0, 0.0], [0.08, 0.0, 0.0], [0.04, -0.23, 0.03]])


def rigid_track(n=80, seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(np.linspace([0, 0, 0], [0.3, -0.4, 1.0], n)).as_matrix()
    t = np.linspace([0.1, -0.5, 0.1], [-0.2, -0.3, 0.0], n)
    T = np.zeros((n, 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, t, 1.0
    keypoints = transform_points(T[:, None], SHAPE - SHAPE.mean(axis=0))
    return T, keypoints + rng.normal(scale=0.0005, size=keypoints.shape)


def test_poses_recover_rigid_motion_and_drop_outliers():
    T, keypoints = rigid_track()
    keypoints[[10, 40]] += [[0, 0, 0], [0, 0, 0.02], [0, 0, 0], [0, 0, 0]]  # one keypoint 2 cm off
    result = poses_from_keypoints(keypoints, max_deviation=0.003)
    assert result.pose_kind == "pose"
    assert result.n_dropped == 2 and not result.kept[10] and not result.kept[40]
    kept = result.kept
    # Same rotation up to a constant object-frame offset Q: R_est = R_true Q. With 0.5 mm
    # noise and a head 8 cm wide, the angle about the handle has sigma ~ 9 mrad: allow 5 sigma.
    Q = np.einsum("nji,njk->nik", T[kept, :3, :3], result.poses[:, :3, :3])
    drift = Rotation.from_matrix(np.einsum("ji,njk->nik", Q[0], Q)).magnitude()
    assert drift.max() < 0.045
    # Origin at the keypoints' mean.
    assert np.allclose(result.poses[:, :3, 3], keypoints[kept].mean(axis=1), atol=1e-3)
    assert np.allclose(result.reference.mean(axis=0), 0, atol=1e-12)


def test_single_keypoint_gives_positions():
    keypoints = np.random.default_rng(1).normal(size=(30, 1, 3))
    result = poses_from_keypoints(keypoints)
    assert result.pose_kind == "position" and result.n_dropped == 0
    assert np.allclose(result.poses[:, :3, 3], keypoints[:, 0])
    assert np.allclose(result.poses[:, :3, :3], np.eye(3))


def test_two_keypoints_is_an_error():
    with pytest.raises(DemoFormatError, match="2 keypoints"):
        poses_from_keypoints(np.zeros((5, 2, 3)))


def test_real_rake_keeps_most_frames(data_dir):
    for path in sorted((data_dir / "demos").glob("rake*.csv")):
        demo = load_demo(path)
        result = poses_from_keypoints(demo.keypoints)
        assert result.deviation[result.kept].max() <= 0.003
        assert result.kept.mean() > 0.6, path.name


def test_given_reference_fixes_the_object_frame():
    _, keypoints = rigid_track(seed=3)
    first = poses_from_keypoints(keypoints[:40])
    second = poses_from_keypoints(keypoints[40:], reference=first.reference)
    assert np.array_equal(second.reference, first.reference)
    with pytest.raises(DemoFormatError, match=r"reference keypoints: expected shape \(4, 3\)"):
        poses_from_keypoints(keypoints, reference=np.zeros((3, 3)))
