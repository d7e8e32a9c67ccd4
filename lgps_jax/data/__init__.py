"""Datasets: loaders returning :class:`Scene` lists, and the object-wise split with label draws."""

from lgps_jax.data.cornell import load_cornell, load_cornell_scene
from lgps_jax.data.errors import DataError, DataWarning
from lgps_jax.data.jacquard import load_jacquard, load_jacquard_scene
from lgps_jax.data.scene import Scene
from lgps_jax.data.split import (
    LabelPool,
    LabelSets,
    Split,
    draw_label_sets,
    draw_labels,
    label_pool,
    object_split,
)

__all__ = [
    "DataError",
    "DataWarning",
    "LabelPool",
    "LabelSets",
    "Scene",
    "Split",
    "draw_label_sets",
    "draw_labels",
    "label_pool",
    "load_cornell",
    "load_cornell_scene",
    "load_jacquard",
    "load_jacquard_scene",
    "object_split",
]
