"""JSON Schema of every configuration file kind, for editors and other tools.

It sits above the tasks and the training configs it describes, so that
:mod:`quadjax.schema` depends on nothing of quadjax. ``quadjax-schema`` writes them.
"""

from pydantic import TypeAdapter

from quadjax.params import PresetFile
from quadjax.plant.randomization import RandomizationSpec
from quadjax.registry import get_task, task_names
from quadjax.training.config import train_config_schema

__all__ = ["json_schemas"]


def json_schemas() -> dict[str, dict]:
    """JSON Schema of every configuration file kind, by file name."""
    out = {
        "params.schema.json": PresetFile.model_json_schema(),
        "randomization.schema.json": RandomizationSpec.model_json_schema(),
        "train.schema.json": train_config_schema(),
    }
    for name in task_names():
        out[f"task-{name}.schema.json"] = TypeAdapter(get_task(name).config_cls).json_schema()
    return out
