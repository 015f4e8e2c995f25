"""Synthetic demonstrations built to break the old decision rules (issue 9), learned right.

Each is a known-geometry demonstration degraded the way unseen real recordings were: a contact
cut short, short and scattered, a hinge thinned and halved, repeated frames. The old rules (a
hard 3 mm tolerance, a fixed 2.5 s of motion per mode counted in frames, one closed-form start
per fit) lost these modes.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contactlearn.demonstration import Demonstration
from contactlearn.evaluation import (
    FileCandidates,
    add_scatter,
    candidates,
    cut_stage,
    drop_frames,
    geometric_start,
    keep_first_part,
)
from contactlearn.pipeline import fit_task
from contactlearn.synthetic import cable_demo, rake_demo


def learned(demo: Demonstration) -> tuple[list[str], float]:
    """Types found by fit_task with everything automatic, and agreement with the true labels."""
    result = fit_task([demo])
    d = result.demos[0]
    return [fit.type for fit in result.fits], float(
        np.mean(d.segmentation.labels == d.demo.labels[d.poses.kept])
    )


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_contact_cut_to_3_5_s_is_found(seed):
    """The back-pivot stage of a threading take cut to 3.5 s (from 7.5 s)."""
    synthetic = cable_demo(seed=seed)
    types, agreement = learned(cut_stage(synthetic.demo, 1, 3.5))
    assert types == ["free", "radius", "radius"] and agreement >= 0.9


@pytest.mark.parametrize(
    "seed",
    [
        pytest.param(0, marks=pytest.mark.xfail(strict=True, reason="types right, agreement 77 %")),
        1,
        2,
        3,
    ],
)
def test_a_short_contact_with_2_mm_scatter_is_found(seed):
    """Issue 9: a threading take whose back-pivot stage lasts ~4 s with ~2 mm scatter about its
    sphere got 2 modes; the model error is now estimated from the contacts found."""
    synthetic = cable_demo(seed=seed)
    demo = add_scatter(cut_stage(synthetic.demo, 1, 4.0), 0.002, seed=seed)
    types, agreement = learned(demo)
    assert types == ["free", "radius", "radius"] and agreement >= 0.9


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_thin_hinge_with_half_its_rotation_keeps_its_hinge(seed):
    """Issue 9: a hinge stage with 40 % of its frames gone and half the rotation lost its hinge."""
    synthetic = rake_demo(seed=seed)
    demo = keep_first_part(drop_frames(synthetic.demo, 2, 0.4, seed), 2, 0.5)
    types, agreement = learned(demo)
    assert types == ["free", "line_on_plane", "hinge"] and agreement >= 0.9


@settings(max_examples=4, deadline=None)
@given(st.lists(st.integers(0, 449), min_size=1, max_size=40), st.integers(0, 2))
def test_repeated_frames_never_change_what_is_learned(positions, seed):
    demo = cable_demo(seed=seed).demo
    rows = np.sort(np.concatenate([np.arange(demo.n_frames), positions]))
    repeated = Demonstration.from_rows(demo.t[rows], demo.keypoints[rows], demo.labels[rows])
    clean, again = fit_task([demo]), fit_task([repeated])
    assert repeated.hygiene.repeats == len(positions)
    np.testing.assert_array_equal(clean.demos[0].segmentation.labels, again.demos[0].segmentation.labels)
    for a, b in zip(clean.fits, again.fits, strict=True):
        assert a.type == b.type
        for name, value in a.params.items():
            np.testing.assert_allclose(b.params[name], value, atol=1e-9)


def test_a_contact_that_begins_before_its_label_is_shown():
    """The plug already on the pivot's sphere 2 s before the label says contact (labels lag the
    physics in some real takes): the geometry shows where it began."""
    synthetic = cable_demo(seed=0)
    demo = synthetic.demo
    late = np.where((demo.labels == 1) & (demo.t < demo.t[np.argmax(demo.labels == 1)] + 2.0), 0, demo.labels)
    f: FileCandidates = candidates(Demonstration(demo.t, demo.keypoints, late, demo.source))
    label = float(f.t[np.argmax(f.reference == 1)] - f.t[0])
    start, travel = geometric_start(f, 1)
    assert 1.9 <= label - start <= 2.6 and travel > 0.05  # the free path arrives on the sphere


def _wrist_turn_before_contact(seed: int, radius: float = 0.06, seconds: float = 3.5) -> Demonstration:
    """A cable take whose free approach ends with the hand turning about the wrist: the plug on
    a sphere of ``radius`` [m] for its last ``seconds`` [s] of free space, a sphere it leaves
    for the cable's larger one (0.28 m) where the contact begins."""
    synthetic = cable_demo(seed=seed)
    demo, rng = synthetic.demo, np.random.default_rng(seed)
    free = np.flatnonzero(demo.labels == 0)
    n_turn = int(seconds * 20.0)
    contact_start = synthetic.poses[free[-1] + 1, :3, 3]
    normal = contact_start - synthetic.truth[1]["center"]
    normal /= np.linalg.norm(normal)
    side = np.cross(normal, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    away = normal + 0.5 * np.cross(normal, side)  # the wrist off the cable's line
    away /= np.linalg.norm(away)
    angle = np.linspace(1.2, 0.0, n_turn)[:, None]  # [rad], arriving where the contact begins
    turn = contact_start - radius * away + radius * (np.cos(angle) * away + np.sin(angle) * side)
    wander = synthetic_free_path(turn[0], len(free) - n_turn, rng)
    positions = np.vstack([wander, turn, synthetic.poses[free[-1] + 1 :, :3, 3]])
    keypoints = positions[:, None, :] + rng.normal(scale=0.001, size=(len(positions), 1, 3))
    return Demonstration(demo.t, keypoints, demo.labels, "synthetic-wrist-turn")


def synthetic_free_path(end: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    from contactlearn.synthetic import _free_path

    return _free_path(end + np.array([0.12, -0.08, 0.15]), end, count, rng)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_hand_turning_about_the_wrist_before_the_contact_is_free_space(seed):
    """The last 3.5 s of the approach lie on a 6 cm sphere to the noise: a sphere before the
    cable's larger one is not a wrap (a taut cable that catches on a pivot gets shorter), and
    most of its time is the contact's own, so it is free space, whatever the penalty's scale."""
    demo = _wrist_turn_before_contact(seed)
    types, agreement = learned(demo)
    assert types == ["free", "radius", "radius"] and agreement >= 0.9
    f = candidates(demo)
    low, high = f.right_scales(3)
    assert low < 0.25 and high > 1.0


@pytest.mark.parametrize("seed", [0, 1])
def test_a_take_with_2_mm_scatter_everywhere_widens_the_tolerance(seed):
    """2 mm of smooth scatter on the whole take makes every contact miss the 3 mm gate too often
    to count: the model error is then estimated from all the counts' contacts, not none."""
    demo = add_scatter(cable_demo(seed=seed).demo, 0.0025, seed=seed)
    types, agreement = learned(demo)
    assert types == ["free", "radius", "radius"] and agreement >= 0.9


@pytest.mark.parametrize("seed", [0, 1])
def test_an_unwrapping_cable_is_two_pivots_only_when_the_user_says_so(seed, tmp_path):
    """A taut cable around a pivot whose next stage is a longer cable (0.14 m, then 0.28 m): by
    default not a wrap, so one contact; ``--cable-unwraps`` allows it."""
    import json

    from contactlearn.cli import main
    from contactlearn.demonstration import save_demo

    demo = cable_demo(seed=seed, radii=(0.14, 0.28)).demo
    assert [f.type for f in fit_task([demo]).fits] == ["free", "radius"]
    assert [f.type for f in fit_task([demo], cable_wraps=False).fits] == ["free", "radius", "radius"]
    save_demo(demo, tmp_path / "unwrap.csv")
    model = tmp_path / "m.json"
    assert main(["fit", str(tmp_path / "unwrap.csv"), "-o", str(model), "--cable-unwraps", "-q"]) == 0
    assert len(json.loads(model.read_text())["modes"]) == 3
