"""The closed loop with teeth: a full ``contactlearn demo`` episode per task must detect the
modes, succeed and recover from every perturbation; without the desired force (F_d = 0, the
ablation) the same task, with the same perturbations, is not done in 1.5 times as long."""

import pytest

pytest.importorskip("mujoco")

from contactlearn.sim.demo_run import run_demo  # noqa: E402
from contactlearn.sim.loop import run_episode  # noqa: E402
from contactlearn.sim.metrics import episode_metrics  # noqa: E402
from contactlearn.sim.robot import make_env  # noqa: E402
from contactlearn.sim.tasks import TASKS, make_controller  # noqa: E402


@pytest.mark.parametrize("task", ["cable", "rake"])
def test_a_full_episode_detects_succeeds_recovers_and_the_ablation_fails(task):
    run = run_demo(task, seed=0, variants=["constraint_aware"])
    aware = run.metrics["constraint_aware"]
    assert aware["detection_accuracy"] >= 0.95, aware["detection_accuracy"]
    assert aware["detection_accuracy_unperturbed"] >= 0.97, aware["detection_accuracy_unperturbed"]
    assert aware["transition_latency_ms"] is not None and aware["transition_latency_ms"] <= 50.0
    assert aware["task_success"] and aware["final_mode_held_s"] >= 1.0 and aware["end_error_cm"] <= 2.0
    kinds = [p["kind"] for p in aware["perturbations"]]
    assert kinds == [plan.kind for plan in TASKS[task].perturbations]  # every one happened
    assert all(p["recovery_s"] is not None and p["recovery_s"] <= 2.0 for p in aware["perturbations"])
    env = make_env(task, run.params, seed=0)
    log = run_episode(
        env,
        make_controller(run.model, run.T_model_in_tcp, TASKS[task], desired_force=False),
        run.T_model_in_tcp,
        path=run.fit.demos[0].poses.poses[:, :3, 3],
        end_target=run.model.modes[-1].trajectory_poses[-1, :3, 3],
        n_modes=len(run.truth),
        plans=TASKS[task].perturbations,
        max_time=1.5 * aware["episode_s"],
    )
    assert not episode_metrics(log, n_modes=len(run.truth))["task_success"]
