"""The geometry declaration (``geometry.toml`` beside a plain PDDL domain, read by
:mod:`tamp.core.compile`): which actions of the domain are geometric, the object each moves and
how; :func:`parse_geometry` validates one, :func:`geometry_schema` is its JSON Schema."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from pydantic import ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from tamp.formats.common import Name, StrictModel, json_schema, validate_model

__all__ = [
    "GEOMETRY_FORMAT",
    "GeometricActionEntry",
    "GeometryFile",
    "parse_geometry",
    "geometry_schema",
]

#: The geometry declaration version this code reads (``format = ...``; optional).
GEOMETRY_FORMAT = "reorient-geometry/1"


class GeometricActionEntry(StrictModel):
    """``[actions.NAME]``: a geometric action of the domain."""

    object: Name = Field(
        description="the action's parameter naming the scene object it moves, e.g. '?o'; its "
        "goal is that object's goal in scene.toml"
    )
    kind: Literal["place", "insert", "hold"] = Field(
        description="place: released at its goal, lowered from above; insert: released at its "
        "goal, moved in along the object's backward direction (an assembly); hold: kept in the "
        "hand at its goal (the scene's goal_kind = 'hold')"
    )


class GeometryFile(StrictModel):
    """A geometry declaration (TOML): which actions of a plain PDDL domain are geometric."""

    model_config = ConfigDict(title="reorient-tamp geometry declaration")

    format: Literal["reorient-geometry/1"] | None = Field(
        None, description=f"file format version; absent means {GEOMETRY_FORMAT!r}"
    )
    actions: dict[Name, GeometricActionEntry] = Field(
        min_length=1, description="the geometric actions, by their name in the domain"
    )

    @model_validator(mode="before")
    @classmethod
    def _version(cls, data: Any) -> Any:
        if isinstance(data, Mapping) and "format" in data and data["format"] != GEOMETRY_FORMAT:
            raise PydanticCustomError(
                "version",
                "{text}",
                {
                    "text": f"unknown geometry format {data['format']!r} "
                    f"(this version reads {GEOMETRY_FORMAT!r})"
                },
            )
        return data


def parse_geometry(data: object, label: str = "geometry.toml") -> GeometryFile:
    """Validate parsed TOML ``data`` as a geometry declaration; ``label`` names the file.

    Raises:
        InputError: one line naming the file, the key path and the problem.
    """
    return validate_model(GeometryFile, data, label, "toml")


def geometry_schema() -> dict:
    """The JSON Schema of geometry declarations (:data:`GEOMETRY_FORMAT`)."""
    return json_schema(GeometryFile, GEOMETRY_FORMAT)
