"""Validation verdicts remembered by plan content.

The validator (:func:`tamp.checks.validate.validate_plan`) is deterministic: the same plan file,
resolved against the same folder, with the same robot description, replayed by the same
validator code, gets the same report. :func:`validate_cached` keeps the reports of *valid*
plans in the persistent result cache (:class:`midlevel.cache.ResultCache`, kind
``"validation"``), keyed by

* the plan without its ``timings`` (the plan's and its actions', which the validator does not
  read): :func:`plan_digest`;
* the folder its file references resolve against, and the size and modification time of the
  robot description it names (the one file the validator reads besides the plan);
* the validator's own source (:func:`validator_digest`: every file of :mod:`tamp.checks.validate`),
  so that any change of the validator's code starts afresh, and the version of kind
  ``"validation"`` (:data:`midlevel.cache.ALGORITHM_VERSIONS`, added by
  :func:`midlevel.cache.make_key`).

An invalid plan is always validated again (its violations are what the caller acts on), and a
cached report says so (:attr:`~tamp.checks.validate.report.ValidationReport.cached`). The planning
service's workers keep reports in memory (a :class:`midlevel.cache.MemoryStore`) by
:func:`validation_key` (:mod:`tamp.tools.serve.warm`).
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lowlevel.errors import ReorientError
from midlevel.cache import ResultCache, make_key
from tamp.checks import validate
from tamp.formats import resolve_reference

if TYPE_CHECKING:  # pragma: no cover
    from tamp.checks.validate import ValidationReport

__all__ = ["plan_digest", "file_stamp", "validation_key", "validator_digest", "validate_cached"]


def _without_timings(plan: object) -> object:
    """``plan`` without the ``timings`` of the plan and of its actions (the two places the plan
    format has them, :class:`tamp.formats.PlanFile` and :class:`tamp.formats.PlanAction`)."""
    if not isinstance(plan, dict):
        return plan
    out = {k: v for k, v in plan.items() if k != "timings"}
    actions = out.get("actions")
    if isinstance(actions, list):
        out["actions"] = [
            {k: v for k, v in a.items() if k != "timings"} if isinstance(a, dict) else a
            for a in actions
        ]
    return out


def plan_digest(plan: dict, *extra: object) -> str:
    """SHA-256 hex of ``plan`` without its ``timings`` entries, and of ``extra``."""
    text = json.dumps([_without_timings(plan), [str(e) for e in extra]], sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def file_stamp(path: str | os.PathLike) -> str:
    """``path:size:mtime_ns`` of a file (``path:missing`` when it cannot be read)."""
    try:
        st = Path(path).stat()
    except OSError:
        return f"{path}:missing"
    return f"{path}:{st.st_size}:{st.st_mtime_ns}"


@lru_cache(maxsize=1)
def validator_digest() -> str:
    """SHA-256 hex of the source files of :mod:`tamp.checks.validate` (read once per process)."""
    folder = Path(__file__).resolve().parents[1] / "checks" / "validate"
    h = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def validation_key(plan: dict, base_dir: str | os.PathLike | None, **options: Any) -> str:
    """The key of ``plan``'s report (see the module docstring); ``options`` are
    :func:`~tamp.checks.validate.validate_plan`'s keyword arguments."""
    base = None if base_dir is None else str(Path(base_dir).resolve())
    robot = plan.get("robot") if isinstance(plan, dict) else None
    urdf = robot.get("urdf") if isinstance(robot, dict) else None
    stamp = ""
    if isinstance(urdf, str):
        try:
            stamp = file_stamp(resolve_reference(urdf, base_dir))
        except ReorientError:
            stamp = urdf
    return plan_digest(plan, base, stamp, sorted(options.items()))


def validate_cached(
    plan: dict,
    base_dir: str | os.PathLike | None,
    cache: object,
    **options: Any,
) -> ValidationReport:
    """:func:`tamp.checks.validate.validate_plan` of ``plan``, or the report of the same plan found
    valid before in ``cache`` (a :class:`~midlevel.cache.ResultCache`, or None for none)."""
    assert cache is None or isinstance(cache, ResultCache), "a ResultCache or None"
    key = None
    if cache is not None:
        key = make_key(
            "validation",
            plan=validation_key(plan, base_dir, **options),
            validator=validator_digest(),
        )
        found = cache.get(key)
        if found is not None:
            try:
                return validate.ValidationReport(
                    ok=True,
                    violations=(),
                    n_states_checked=int(found["n_states_checked"]),
                    motion_checked=bool(found["motion_checked"]),
                    coarse_actions=tuple(int(a) for a in found["coarse_actions"]),
                    cached=True,
                )
            except (KeyError, ValueError, TypeError):
                pass  # an entry of another layout: validate again and replace it
    folder = None if base_dir is None else Path(base_dir)  # what the validator makes of it
    report = validate.validate_plan(plan, base_dir=folder, **options)
    if cache is not None and key is not None and report.ok:
        cache.put(
            key,
            {
                "n_states_checked": np.array(report.n_states_checked),
                "motion_checked": np.array(report.motion_checked),
                "coarse_actions": np.array(report.coarse_actions, dtype=np.int64),
            },
            kind="validation",
        )
    return report
