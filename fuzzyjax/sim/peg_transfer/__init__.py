"""The bimanual peg-transfer simulator (MJX) and the scripted operators' hands."""

from fuzzyjax.sim.peg_transfer.operators import Obs, Style, StyleConfig, TaskGeometry, draw_style
from fuzzyjax.sim.peg_transfer.scene import (
    Controller,
    Episode,
    Outcome,
    Record,
    Scene,
    SceneConfig,
    build_model,
    draw_episodes,
    grasp_update,
    make_rollout,
    make_scene,
    placed,
    scripted_right,
    task_outcome,
)

__all__ = [
    "Controller",
    "Episode",
    "Obs",
    "Outcome",
    "Record",
    "Scene",
    "SceneConfig",
    "Style",
    "StyleConfig",
    "TaskGeometry",
    "build_model",
    "draw_episodes",
    "draw_style",
    "grasp_update",
    "make_rollout",
    "make_scene",
    "placed",
    "scripted_right",
    "task_outcome",
]
