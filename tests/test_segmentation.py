"""Segmentation: synthetic demonstrations with known segments, the DP's optimality, the paper's
GMM, errors. Free space here wanders in 3-D and turns about changing axes, as a hand does, so
that no constraint explains it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import norm
from sklearn.base import clone

from contactlearn.errors import FitError
from contactlearn.geometry import pose_from_rotation_translation, poses_from_positions
from contactlearn.keypoints import poses_from_keypoints
from contactlearn.segmentation import (
    ConstraintSegmenter,
    GMMSegmenter,
    PoseTrack,
    Segmentation,
    contiguous_labels,
    motion_evidence,
    observed_time,
    projected_weights,
    segment,
)
from contactlearn.segmentation.boundaries import edge_of_run

RATE = 25.0  # [Hz]
NOISE = 0.001  # keypoint noise [m]
RAKE_KEYPOINTS = np.array([[-0.05, 0.0, 0.0], [0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.25, 0.06]])


# --- synthetic demonstrations -----------------------------------------------------------------


def _wander(rng: np.random.Generator, count: int, amplitude: float, dims: int = 3) -> np.ndarray:
    """Smooth random motion (sums of sines), fading out over the last fifth, (count, dims)."""
    s = np.linspace(0.0, 1.0, count)[:, None]
    out = np.zeros((count, dims))
    for freq in (2.1, 3.9, 6.3):
        phase = rng.uniform(0, 2 * np.pi, dims)
        out += rng.normal(scale=amplitude, size=dims) * np.sin(2 * np.pi * freq * s + phase)
    return out * np.minimum(1.0, (1.0 - s) / 0.2)


def _free_positions(end, count, rng, offset) -> np.ndarray:
    """A hand moving freely in 3-D from ``end + offset`` and arriving at ``end`` [m]."""
    s = np.linspace(0.0, 1.0, count)[:, None]
    approach = (end + offset) * (1 - s) + end * s
    return approach + _wander(rng, count, 0.04)


def _sphere_arc(centre, start, count, rng, sweep=0.3) -> np.ndarray:
    """Positions on the sphere through ``start`` around ``centre``, sweeping a 2-D patch."""
    radius = np.linalg.norm(start - centre)
    v0 = (start - centre) / radius
    e1 = np.cross(v0, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(v0, e1)
    s = np.linspace(0.0, 1.0, count)
    phase = rng.uniform(0, 2 * np.pi)
    a = sweep * np.sin(2 * np.pi * s + phase) - sweep * np.sin(phase)
    b = 0.7 * sweep * np.sin(2 * np.pi * 1.5 * s)
    w = a[:, None] * e1 + b[:, None] * e2  # tangent rotation vector at v0
    angle = np.linalg.norm(w, axis=1, keepdims=True)
    axis = np.divide(w, angle, out=np.zeros_like(w), where=angle > 0)
    direction = v0 * np.cos(angle) + axis * np.sin(angle)
    return centre + radius * direction


def cable_demo(n_spheres: int, seed: int, seconds: float = 8.0):
    """A plug: free, then taut around one pivot, then (optionally) around a second one."""
    rng = np.random.default_rng(seed)
    count = int(seconds * RATE)
    start, pivot = np.array([-0.2, -0.55, 0.05]), np.array([-0.31, -0.36, -0.04])
    arcs = [_sphere_arc(pivot, start, count, rng)]
    if n_spheres == 2:
        end = arcs[0][-1]
        centre = end + 0.14 * np.array([0.3, 0.8, -0.52]) / np.linalg.norm([0.3, 0.8, -0.52])
        arcs.append(_sphere_arc(centre, end, count, rng))
    inward = (pivot - start) / np.linalg.norm(pivot - start)  # slack cable: inside the sphere
    free = _free_positions(start, count, rng, 0.1 * inward + np.array([0.04, 0.0, 0.06]))
    positions = np.vstack([free, *arcs])
    labels = np.repeat(np.arange(n_spheres + 1), count)
    noisy = positions + rng.normal(scale=NOISE, size=positions.shape)
    return np.arange(len(positions)) / RATE, poses_from_positions(noisy), labels


def rake_demo(seed: int, seconds: float = 8.0, tilt_deg: float = 3.0):
    """A rake: free in the air (turning about changing axes), then its head edge on a tilted
    table, sliding and turning; keypoints with noise, poses by Kabsch."""
    rng = np.random.default_rng(seed)
    count = int(seconds * RATE)
    table = Rotation.from_rotvec(np.radians(tilt_deg) * np.array([1.0, 0.5, 0.0]) / np.sqrt(1.25))
    s = np.linspace(0.0, 1.0, count)
    yaw = 0.5 * np.sin(2 * np.pi * s)
    roll = 0.4 + 0.2 * np.sin(2 * np.pi * 1.5 * s)  # about the head edge (object x)
    in_plane = np.column_stack([0.1 * np.sin(2 * np.pi * s), 0.2 * s, np.zeros(count)])
    rotations = table * Rotation.from_euler("ZX", np.column_stack([yaw, roll]))  # intrinsic
    contact = pose_from_rotation_translation(
        rotations.as_matrix(), table.apply(in_plane) + np.array([-0.2, -0.5, 0.01])
    )
    turn = Rotation.from_rotvec(_wander(rng, count, 0.3)) * Rotation.from_matrix(contact[0, :3, :3])
    above = np.array([0.08, -0.06, 0.12])  # comes down onto the table
    free = pose_from_rotation_translation(
        turn.as_matrix(), _free_positions(contact[0, :3, 3], count, rng, above)
    )
    poses = np.concatenate([free, contact])
    keypoints = np.einsum("nij,kj->nki", poses[:, :3, :3], RAKE_KEYPOINTS) + poses[:, None, :3, 3]
    keypoints += rng.normal(scale=NOISE, size=keypoints.shape)
    kp = poses_from_keypoints(keypoints)
    labels = np.repeat([0, 1], count)[kp.kept]
    return np.arange(len(poses))[kp.kept] / RATE, kp.poses, labels, kp.reference


# --- recovering known segments ----------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_free_then_two_sphere_arcs(seed):
    """3 modes found; >= 94 % agreement (94.5-99.3 % measured): the hand settles slowly onto
    the sphere, and contact is taken to start where it has settled, up to 0.84 s late (seed 2)."""
    t, poses, truth = cable_demo(n_spheres=2, seed=seed)
    seg = segment(t, poses, pose_kind="position")
    assert seg.n_modes == 3
    assert np.mean(seg.labels == truth) >= 0.94


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_free_then_one_sphere_arc(seed):
    t, poses, truth = cable_demo(n_spheres=1, seed=seed)
    seg = segment(t, poses, pose_kind="position")
    assert seg.n_modes == 2
    assert np.mean(seg.labels == truth) >= 0.95


@pytest.mark.parametrize("seed", [0, 1])
def test_free_then_line_on_plane(seed):
    t, poses, truth, reference = rake_demo(seed)
    segmenter = ConstraintSegmenter().fit(PoseTrack(t, poses, "pose", reference))
    assert segmenter.n_modes_ == 2
    assert segmenter.constraint_types_ == ["free", "line_on_plane"]
    assert np.mean(segmenter.labels_[0] == truth) >= 0.95


def test_observed_time_counts_each_gap_up_to_max_gap():
    """What rejects rake_5's lowering (1.8 s seen, then a 2 s gap) as a contact; see
    test_real_segmentation."""
    assert observed_time([0.0, 0.1, 0.2, 2.2, 2.3], 0.5) == pytest.approx(0.8)
    assert observed_time([0.0, 0.1, 0.2, 2.2, 2.3], np.inf) == pytest.approx(2.3)


def test_a_run_of_frames_ends_at_a_break_not_at_a_glitch():
    t = np.arange(20) * 0.04  # 25 Hz
    holds = np.ones(20, dtype=bool)
    holds[[12, 13]] = False  # a 0.08 s glitch
    holds[2:9] = False  # a 0.24 s break
    assert edge_of_run(holds, 19, -1, t, 0.2) == 9
    assert edge_of_run(holds, 9, +1, t, 0.2) == 19
    assert edge_of_run(holds, 19, -1, t, 0.04) == 14


def test_given_number_of_modes_is_kept_and_scored_alone():
    t, poses, truth = cable_demo(n_spheres=2, seed=3)
    seg = segment(t, poses, n_modes=3, pose_kind="position")
    assert seg.n_modes == 3 and list(seg.scores) == [3]
    assert np.mean(seg.labels == truth) >= 0.95


def test_auto_scores_every_count_and_picks_the_least():
    t, poses, _ = cable_demo(n_spheres=2, seed=0)
    seg = segment(t, poses, pose_kind="position", max_modes=4)
    assert sorted(seg.scores) == [1, 2, 3, 4]
    assert seg.n_modes == min(seg.scores, key=seg.scores.get)


# --- the result's shape: contiguity and order ---------------------------------------------------


@pytest.mark.parametrize("method", ["constraint", "gmm"])
def test_labels_are_contiguous_and_in_time_order(method):
    t, poses, _ = cable_demo(n_spheres=2, seed=4)
    seg = segment(t, poses, n_modes=3, pose_kind="position", method=method)
    steps = np.diff(seg.labels)
    assert seg.labels[0] == 0 and seg.labels[-1] == 2
    assert set(np.unique(steps)) <= {0, 1}
    np.testing.assert_array_equal(seg.boundaries(), np.flatnonzero(steps) + 1)
    assert seg.weights.shape == (len(t), 3)
    np.testing.assert_allclose(seg.weights.sum(axis=1), 1.0)


@pytest.mark.parametrize("n_modes", [3, 4])
def test_more_modes_than_contacts_still_gives_contiguous_modes(n_modes):
    """One sphere forced into several modes: each sphere mode's constraint holds to the end."""
    t, poses, truth = cable_demo(n_spheres=1, seed=0)
    seg = segment(t, poses, n_modes=n_modes, pose_kind="position")
    assert np.array_equal(np.unique(seg.labels), np.arange(n_modes))
    assert np.all(np.diff(seg.labels) >= 0)
    assert np.bincount(seg.labels).min() >= 10


def test_every_mode_lasts_at_least_min_duration():
    t, poses, _ = cable_demo(n_spheres=2, seed=5)
    seg = segment(t, poses, n_modes=4, pose_kind="position", min_duration=3.0)
    edges = np.concatenate([[0], seg.boundaries(), [len(t)]])
    assert all(t[b - 1] - t[a] >= 3.0 for a, b in zip(edges[:-1], edges[1:], strict=True))


def test_boundaries():
    seg = Segmentation(np.array([0, 0, 1, 1, 1, 2]), np.full((6, 3), 1 / 3), 3)
    np.testing.assert_array_equal(seg.boundaries(), [2, 5])


# --- the exact dynamic program ------------------------------------------------------------------


def _brute_force(cost: np.ndarray, min_frames: int) -> float:
    n, m = cost.shape
    best = np.inf
    for cuts in itertools.combinations(range(1, n), m - 1):
        edges = (0, *cuts, n)
        if min(b - a for a, b in itertools.pairwise(edges)) < min_frames:
            continue
        total = sum(cost[a:b, k].sum() for k, (a, b) in enumerate(itertools.pairwise(edges)))
        best = min(best, total)
    return best


@pytest.mark.parametrize("seed", range(6))
def test_contiguous_labels_is_the_exact_optimum(seed):
    rng = np.random.default_rng(seed)
    n, m, min_frames = 13, 3, 2
    cost = rng.uniform(size=(n, m))
    labels = contiguous_labels(cost, min_frames)
    assert set(np.unique(np.diff(labels))) <= {0, 1} and labels[0] == 0 and labels[-1] == m - 1
    assert cost[np.arange(n), labels].sum() == pytest.approx(_brute_force(cost, min_frames))


def test_contiguous_labels_honours_min_duration_in_time():
    t = np.concatenate([np.arange(5) * 0.1, 10 + np.arange(5) * 0.1])  # a gap of ~10 s
    cost = np.column_stack([np.zeros(10), -np.ones(10)])  # mode 1 wants every frame
    labels = contiguous_labels(cost, 1, t=t, min_duration=0.35)
    np.testing.assert_array_equal(labels, [0, 0, 0, 0, 0, 1, 1, 1, 1, 1])  # 0.4 s >= 0.35 s


def test_contiguous_labels_rejects_too_many_modes():
    with pytest.raises(FitError, match="cannot hold 4 modes"):
        contiguous_labels(np.zeros((7, 4)), 2)


# --- the paper's GMM ------------------------------------------------------------------------------


def test_projected_weights_are_the_time_marginal_responsibilities():
    t, poses, _ = cable_demo(n_spheres=1, seed=0)
    segmenter = GMMSegmenter(n_modes=2).fit(PoseTrack(t, poses, "position"))
    gmm, order = segmenter.gmms_[0], segmenter.orders_[0]
    tau = (t - t.mean()) / t.std()  # the standardized time feature
    direct = gmm.weights_ * norm.pdf(tau[:, None], gmm.means_[:, 0], np.sqrt(gmm.covariances_[:, 0, 0]))
    direct /= direct.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(projected_weights(gmm, tau), direct, atol=1e-9)
    np.testing.assert_allclose(segmenter.weights_[0], direct[:, order], atol=1e-9)
    assert np.all(np.diff(gmm.means_[order, 0]) > 0)  # modes in time order


def test_paper_method_is_seeded():
    t, poses, _ = cable_demo(n_spheres=2, seed=1)
    a = segment(t, poses, n_modes=3, pose_kind="position", method="gmm", random_state=7)
    b = segment(t, poses, n_modes=3, pose_kind="position", method="gmm", random_state=7)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.weights, b.weights)


@pytest.mark.parametrize("cls", [ConstraintSegmenter, GMMSegmenter])
def test_estimator_contract(cls):
    """Settings in __init__ (keyword-only), cloned by scikit-learn, fit returns self, results
    in attributes ending in _; without scikit-learn's base class (its import alone costs as
    much as the GaussianMixture)."""
    segmenter = cls(n_modes=3, max_modes=5)
    copy = clone(segmenter)
    assert copy is not segmenter and copy.get_params() == segmenter.get_params()
    assert copy.set_params(max_modes=6).max_modes == 6 and segmenter.max_modes == 5
    assert repr(segmenter) == f"{cls.__name__}(max_modes=5, n_modes=3)"
    with pytest.raises(ValueError, match="unknown setting 'tolerance_mm'"):
        segmenter.set_params(tolerance_mm=2)
    t, poses, _ = cable_demo(n_spheres=1, seed=2)
    assert segmenter.fit(PoseTrack(t, poses, "position")) is segmenter
    assert segmenter.labels_[0].shape == (len(t),) and segmenter.n_modes_ == 3
    assert not hasattr(cls(), "labels_")


def test_the_default_method_does_not_import_scikit_learn():
    import subprocess
    import sys

    code = (
        "import sys; from contactlearn.pipeline import fit_task; from contactlearn.synthetic "
        "import cable_demo; fit_task([cable_demo(seed=0).demo]); assert 'sklearn' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_long_demonstration_is_decided_on_thinned_frames():
    """max_frames bounds the cost: every frame then takes the nearest decided frame's label."""
    t, poses, truth = cable_demo(n_spheres=2, seed=0)
    thinned = ConstraintSegmenter(max_frames=300).fit(PoseTrack(t, poses, "position"))
    assert thinned.n_modes_ == 3 and thinned.labels_[0].shape == (len(t),)
    assert np.mean(thinned.labels_[0] == truth) >= 0.94


def test_a_slow_long_demonstration_segments_like_a_short_one():
    """The same motion 50 times slower (20 min at 25 Hz, 0.1-0.5 mm per frame under 1 mm of
    noise): thinned to max_frames, the kept frames lie further apart than the motion window,
    and noise alone moves a frame more than the motion does in it. The evidence, measured on
    all the frames without their noise, still finds the same modes."""
    t, poses, truth = cable_demo(n_spheres=2, seed=0, seconds=400.0)
    segmenter = ConstraintSegmenter().fit(PoseTrack(t, poses, "position"))
    assert segmenter.constraint_types_ == ["free", "radius", "radius"]
    assert np.mean(segmenter.labels_[0] == truth) >= 0.94


def test_motion_evidence_leaves_out_the_noise():
    """At rest under 1 mm noise the evidence is near 0 (not the ~0.25 of two frames' noise); a slow
    motion, 2 mm/s (1 mm per 0.5 s window, under the noise of one frame), gets its own share."""
    rng = np.random.default_rng(0)
    t = np.arange(20_000) / 100.0
    positions = np.zeros((len(t), 3))
    positions[10_000:, 0] = 0.002 * (t[10_000:] - t[10_000])
    noisy = positions + rng.normal(scale=NOISE, size=positions.shape)
    evidence = motion_evidence(t, poses_from_positions(noisy), window=0.5, scale=0.01)
    assert np.mean(evidence[:9_900]) < 0.05
    assert np.mean(evidence[10_100:]) == pytest.approx(0.1, rel=0.2)


def test_demonstrations_of_one_task_share_the_mode_count():
    one, two = (cable_demo(n_spheres=2, seed=s) for s in (0, 1))
    segmenter = ConstraintSegmenter().fit([PoseTrack(t, poses, "position") for t, poses, _ in (one, two)])
    assert segmenter.n_modes_ == 3 and len(segmenter.labels_) == 2
    for labels, (_, _, truth) in zip(segmenter.labels_, (one, two), strict=True):
        assert np.mean(labels == truth) >= 0.94


def test_motion_evidence_is_zero_at_rest_and_one_when_moving():
    t = np.arange(100) / RATE
    positions = np.zeros((100, 3))
    positions[50:, 0] = 0.2 * (t[50:] - t[50])  # rests, then moves at 0.2 m/s
    evidence = motion_evidence(t, poses_from_positions(positions), window=0.5, scale=0.01)
    assert np.all(evidence[:40] == 0.0) and np.all(evidence[60:] == 1.0)


# --- bad input ------------------------------------------------------------------------------------


def test_bad_input_is_reported():
    t, poses, _ = cable_demo(n_spheres=1, seed=0)
    with pytest.raises(FitError, match="t: expected .* increasing"):
        segment(t[::-1], poses, pose_kind="position")
    with pytest.raises(FitError, match="expected 100 poses"):
        segment(t[:100], poses, pose_kind="position")
    with pytest.raises(FitError, match=r"shape \(N, 4, 4\)"):
        segment(t, poses[:, :3], pose_kind="position")
    with pytest.raises(FitError, match="pose_kind: expected 'position' or 'pose'"):
        segment(t, poses, pose_kind="euler")
    with pytest.raises(FitError, match="n_modes: expected 'auto' or a positive integer"):
        segment(t, poses, n_modes=0, pose_kind="position")
    with pytest.raises(FitError, match="method: expected one of constraint, gmm, got 'hmm'"):
        segment(t, poses, pose_kind="position", method="hmm")
    with pytest.raises(ValueError, match="penalty: expected a positive number"):
        segment(t, poses, pose_kind="position", penalty=-1.0)
    with pytest.raises(FitError, match="expected a PoseTrack or a non-empty sequence"):
        ConstraintSegmenter().fit([])
    with pytest.raises(FitError, match="cannot hold"):
        segment(t[:15], poses[:15], n_modes=2, pose_kind="position")
    with pytest.raises(FitError, match=r"15 frames over 0.6 s cannot hold 1 mode\(s\) of at least"):
        segment(t[:15], poses[:15], pose_kind="position")  # shorter than min_duration


def test_plot_segmentation_writes_an_image(tmp_path):
    from contactlearn.plots import plot_segmentation

    t, poses, truth = cable_demo(n_spheres=1, seed=0)
    seg = segment(t, poses, n_modes=2, pose_kind="position")
    path = plot_segmentation(tmp_path / "seg.png", t, poses, seg, reference_labels=truth)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_closed_form_smallest_eigenvalue_matches_lapack():
    from contactlearn.segmentation.changepoint import _smallest_eigenvalue

    rng = np.random.default_rng(0)
    X = rng.normal(size=(500, 3, 3))
    A = np.concatenate([X @ X.transpose(0, 2, 1), [np.diag([1e-6, 1.0, 2.0]), 2.0 * np.eye(3)]])
    np.testing.assert_allclose(_smallest_eigenvalue(A), np.linalg.eigvalsh(A)[:, 0], atol=1e-12)


def _two_contacts(first: str, second: str, first_everywhere: bool):
    """Frames of 10 s at 20 Hz, contact 1 before 5 s and contact 2 after; contact 1's
    constraint holds on every frame (``first_everywhere``) or only on its own."""
    from contactlearn.constraints import get_constraint
    from contactlearn.segmentation.evidence import Frames, ModeFit

    t = np.arange(200) / 20.0
    late = t >= 5.0
    frames = Frames(t=t, poses=np.tile(np.eye(4), (200, 1, 1)), keypoints=None, evidence=np.ones(200),
                    n_dof=6, pose_kind="pose", tolerance=0.003, min_duration=2.5, min_frames=10,
                    max_gap=0.5)  # fmt: skip
    near, far = np.zeros(200), np.full(200, 0.05)  # [m]
    fits = [ModeFit(get_constraint(first), [{}], [near if first_everywhere else np.where(late, far, near)]),
            ModeFit(get_constraint(second), [{}], [np.where(late, near, far)])]  # fmt: skip
    return fits, [~late, late], frames


def test_a_contact_is_seen_only_where_no_neighbour_explains_its_frames_as_well():
    from contactlearn.segmentation.evidence import _own_time

    fits, masks, frames = _two_contacts("line_on_plane", "line_on_plane", first_everywhere=True)
    assert _own_time(fits, 1, masks[1], frames, 0) == 0.0  # the first plane holds there too
    assert _own_time(fits, 0, masks[0], frames, 0) == pytest.approx(5.0, abs=0.06)
    # a hinge about the plane's line keeps the line on the plane: the hinge's frames are its own
    fits, masks, frames = _two_contacts("line_on_plane", "hinge", first_everywhere=True)
    assert _own_time(fits, 1, masks[1], frames, 0) == pytest.approx(5.0, abs=0.06)


def test_a_cable_pivot_after_a_cable_pivot_must_be_a_wrap():
    from contactlearn.constraints import get_constraint
    from contactlearn.segmentation.evidence import ModeFit, _wraps

    radius = get_constraint("radius")

    def fit(r):
        return ModeFit(radius, [{"center": np.zeros(3), "radius": np.asarray(r)}], [np.zeros(1)])

    assert _wraps(fit(0.28), fit(0.14))  # the cable caught on a further pivot: shorter
    assert not _wraps(fit(0.06), fit(0.28))  # a small sphere before the cable's: no cable
    assert _wraps(ModeFit(get_constraint("line_on_plane"), [{}], [np.zeros(1)]), fit(0.28))
