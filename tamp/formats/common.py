"""What every file format of the project shares: the strict base model (:class:`StrictModel`,
unknown keys named with the nearest valid key), the field types (finite numbers, fixed-length
vectors, rigid pose matrices checked by :func:`rigid_problem`) and the one-line error messages
of a failed validation (:func:`format_validation_error`, :func:`validate_model`)."""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, TypeVar

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)
from pydantic_core import PydanticCustomError

from lowlevel.errors import InputError

__all__ = [
    "RIGID_TOL",
    "GOAL_TAGS",
    "Number",
    "Positive",
    "NonNegative",
    "Vec2",
    "Vec3",
    "Row4",
    "Matrix4",
    "Name",
    "Pose4",
    "rigid_problem",
    "StrictModel",
    "format_validation_error",
    "validate_model",
    "json_schema",
]

#: Largest deviation of ``R^T R`` from the identity, and of the last row from ``[0, 0, 0, 1]``,
#: accepted in a pose matrix (dimensionless).
RIGID_TOL = 1e-5

#: Tags of the two forms of a scene goal (dropped from error locations).
GOAL_TAGS = ("goal-pose", "goal-placement")

# --------------------------------------------------------------------------------------------
# field types
# --------------------------------------------------------------------------------------------
Number = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(allow_inf_nan=False, gt=0)]
NonNegative = Annotated[float, Field(allow_inf_nan=False, ge=0)]


def _exactly(n: int):
    """A before-validator: a list must have exactly ``n`` entries."""

    def check(v: Any) -> Any:
        if isinstance(v, list) and len(v) != n:
            raise PydanticCustomError(
                "length", "expected exactly {n} values, got {m}", {"n": n, "m": len(v)}
            )
        return v

    return BeforeValidator(check)


Vec2 = Annotated[list[Number], Field(min_length=2, max_length=2), _exactly(2)]
Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3), _exactly(3)]
Row4 = Annotated[list[Number], Field(min_length=4, max_length=4), _exactly(4)]
Matrix4 = Annotated[
    list[Row4],
    Field(min_length=4, max_length=4, description="row-major 4x4 rigid transform (metres)"),
    _exactly(4),
]
Name = Annotated[str, Field(min_length=1)]


def rigid_problem(T: np.ndarray, tol: float = RIGID_TOL) -> str:
    """Why the ``(4, 4)`` float matrix ``T`` is not a rigid transform ('' when it is)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        return f"expected a 4x4 matrix, got shape {T.shape}"
    if not np.all(np.isfinite(T)):
        return "contains NaN or inf"
    if np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        return f"last row must be [0, 0, 0, 1], got {T[3].tolist()}"
    R = T[:3, :3]
    dev = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if dev > tol:
        scales = np.linalg.svd(R, compute_uv=False)
        if np.max(np.abs(scales - 1.0)) > tol:
            what = "scale" if np.ptp(scales) <= tol else "scale or skew"
            return (
                f"rotation part has {what} (singular values "
                f"{', '.join(f'{s:.4g}' for s in scales)}, expected 1)"
            )
        return f"rotation part is not orthonormal (R^T R deviates from I by {dev:.3g})"
    if np.linalg.det(R) < 0:
        return "rotation part is a reflection (determinant -1)"
    return ""


def _rigid(rows: list[list[float]]) -> list[list[float]]:
    problem = rigid_problem(np.array(rows, dtype=np.float64))
    if problem:
        raise PydanticCustomError(
            "not_rigid", "not a rigid transform: {problem}", {"problem": problem}
        )
    return rows


#: A rigid 4x4 pose matrix (validated by :func:`rigid_problem`).
Pose4 = Annotated[Matrix4, AfterValidator(_rigid)]


# --------------------------------------------------------------------------------------------
# strict base model: unknown keys named with the nearest valid key
# --------------------------------------------------------------------------------------------
class StrictModel(BaseModel):
    """Base of every file format's models: unknown keys are errors naming the nearest valid
    key, values are not coerced, models are frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, populate_by_name=False, frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, Mapping):
            known = [f.alias or n for n, f in cls.model_fields.items()]
            for key in data:
                if key not in known:
                    close = difflib.get_close_matches(str(key), known, n=1, cutoff=0.6)
                    hint = (
                        f"did you mean {close[0]!r}?"
                        if close
                        else f"valid keys: {', '.join(known)}"
                    )
                    raise PydanticCustomError(
                        "unknown_key", "unknown key ({hint})", {"key": str(key), "hint": hint}
                    )
        return data


# --------------------------------------------------------------------------------------------
# error messages
# --------------------------------------------------------------------------------------------
def _loc(parts: Sequence[object]) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


def _show(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        return f"an array of {len(value)}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _message(err: Mapping, style: str) -> tuple[list[object], str]:
    """The location and the one-line message of one pydantic error."""
    loc = [p for p in err.get("loc", ()) if not (isinstance(p, str) and p.startswith("function-"))]
    loc = [p for p in loc if p not in ("list[...]", *GOAL_TAGS)]
    kind = err.get("type", "")
    got = err.get("input")
    ctx = err.get("ctx") or {}
    table = "table" if style == "toml" else "object"
    if kind == "unknown_key":
        return loc + [ctx.get("key", "?")], f"unknown key ({ctx.get('hint', '')})"
    if kind == "missing":
        return loc, "missing required key"
    if kind in ("float_type", "float_parsing"):
        return loc, f"expected a number, got {_show(got)}"
    if kind == "finite_number":
        return loc, f"expected a finite number, got {_show(got)}"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return loc, f"expected an integer, got {_show(got)}"
    if kind in ("string_type", "string_too_short"):
        return loc, (
            "expected a non-empty string" if kind == "string_too_short" else
            f"expected a string, got {_show(got)}"
        )  # fmt: skip
    if kind == "bool_type":
        return loc, f"expected true or false, got {_show(got)}"
    if kind in ("list_type", "tuple_type"):
        if style == "toml" and isinstance(got, Mapping) and loc and isinstance(loc[-1], str):
            name = loc[-1]
            hint = f" (did you mean '{name[:-1]}'?)" if name == "robots" else ""
            return loc, (
                f"expected an array of tables: write [[{name}]] for each entry, not [{name}]{hint}"
            )
        return loc, f"expected an array, got {_show(got)}"
    if kind in ("too_short", "too_long"):
        lo, hi = ctx.get("min_length"), ctx.get("max_length")
        n = ctx.get("actual_length")
        if kind == "too_long" and n is None and isinstance(got, list | tuple):
            n = len(got)
        want = (
            f"exactly {hi}"
            if lo is not None and lo == hi
            else (f"at least {lo}" if kind == "too_short" else f"at most {hi}")
        )
        return loc, f"expected {want} values, got {n}"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return loc, f"expected a {table}, got {_show(got)}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<"}.get(kind, "<=")
        bound = next(iter(ctx.values()), "?")
        return loc, f"must be {op} {bound:g}, got {_show(got)}" if isinstance(
            bound, int | float
        ) else f"must be {op} {bound}, got {_show(got)}"
    if kind == "literal_error":
        return loc, f"expected one of {ctx.get('expected', '?')}, got {_show(got)}"
    return loc, str(err.get("msg", kind))


def format_validation_error(
    exc: ValidationError, label: str, style: str = "toml", prefix: Sequence[object] = ()
) -> str:
    """One line for the first error of ``exc``: ``label: key.path: what is wrong``."""
    errors = exc.errors(include_url=False)
    loc, msg = _message(errors[0], style)
    where = _loc([*prefix, *loc])
    more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
    return f"{label}: {where}: {msg}{more}" if where else f"{label}: {msg}{more}"


_ModelT = TypeVar("_ModelT", bound=BaseModel)


def validate_model(
    model: type[_ModelT],
    data: object,
    label: str,
    style: str,
    prefix: Sequence[object] = (),
) -> _ModelT:
    """``model`` validated from ``data``, or one :class:`InputError` line (``style`` ``toml``
    or ``json`` words the message)."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, label, style, prefix)) from None


def json_schema(model: type[BaseModel], version: str) -> dict:
    """The JSON Schema (draft 2020-12) of ``model``, identified by its format ``version``."""
    out = model.model_json_schema(by_alias=True)
    out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    out["$id"] = f"urn:reorient-tamp:{version}"
    return out
