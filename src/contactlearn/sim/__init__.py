"""MuJoCo simulation of the paper's two tasks, with ground truth (the optional ``[sim]`` extra).

``import contactlearn`` never imports this package; importing it does not import MuJoCo either
until an environment is built.

- :mod:`.scenes`: :class:`CableSceneParams`, :class:`RakeSceneParams` (frozen, ``sample(seed)``)
  and the MJCF built from them;
- :mod:`.robot`: :class:`CableEnv`, :class:`RakeEnv` (``reset``, ``step(T_tcp_target)``,
  ``step_hand``), :class:`Observation`, :func:`make_env`;
- :mod:`.ground_truth`: the active constraint per step and the true geometry per mode;
- :mod:`.demonstrator`: :func:`record_demonstration` (3-D keypoint noise, or through a pinhole
  RGB-D camera: :func:`workspace_view`), :func:`write_demo_csv`;
- :mod:`.render`: :func:`render` offscreen pictures;
- the closed loop of ``contactlearn demo``: :mod:`.observe` (how the demonstration is seen),
  :mod:`.tasks` (settings and controller per task), :mod:`.loop` (:func:`~.loop.run_episode`,
  :class:`~.loop.EpisodeStepper`), :mod:`.perturbations`, :mod:`.metrics`, :mod:`.demo_run`
  (:func:`~.demo_run.run_demo`, the stages strung together) and :mod:`.results`
  (``metrics.json``).

Examples
--------
>>> from contactlearn.sim import CableEnv, CableSceneParams, record_demonstration
>>> env = CableEnv(CableSceneParams.sample(3), seed=3)
>>> demo = record_demonstration(env, seed=3)        # doctest: +SKIP
>>> obs = env.reset()
>>> obs = env.step(obs.T_tcp_in_base)               # hold still for 2 ms
>>> obs.truth.mode
'slack'
"""

from __future__ import annotations

from .demonstrator import (
    CameraSettings,
    SimDemonstration,
    Stroke,
    cable_strokes,
    rake_strokes,
    record_demonstration,
    workspace_view,
    write_demo_csv,
)
from .ground_truth import (
    CABLE_MODES,
    RAKE_MODES,
    CableTruth,
    RakeTruth,
    cable_constraints,
    geometry_errors,
    rake_constraints,
)
from .robot import CableEnv, HandGains, Observation, RakeEnv, SimEnv, make_env
from .scenes import TIMESTEP, CableSceneParams, RakeSceneParams

__all__ = [
    "CABLE_MODES",
    "RAKE_MODES",
    "TIMESTEP",
    "CableEnv",
    "CableSceneParams",
    "CableTruth",
    "CameraSettings",
    "HandGains",
    "Observation",
    "RakeEnv",
    "RakeSceneParams",
    "RakeTruth",
    "SimDemonstration",
    "SimEnv",
    "Stroke",
    "cable_constraints",
    "cable_strokes",
    "geometry_errors",
    "make_env",
    "rake_constraints",
    "rake_strokes",
    "record_demonstration",
    "workspace_view",
    "write_demo_csv",
]
