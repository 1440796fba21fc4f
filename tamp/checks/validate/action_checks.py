"""The checks of a plan's actions, one after the other: what the single-arm and the multi-arm
checks share (:class:`ActionChecks`): reading each action, reporting an unreadable one as a
``format`` violation, and what an unreadable action leaves unknown."""

from __future__ import annotations

from lowlevel.errors import InputError
from tamp.checks.validate.report import Collector, PlanFormatError, Violation
from tamp.checks.validate.scene import ReplayScene
from tamp.formats import PlanAction, parse_plan_action

__all__ = ["ActionChecks"]


class ActionChecks:
    """Base of the action checks: subclasses set ``scene`` (the replay scene whose objects an
    unreadable action leaves unknown) and implement :meth:`_replay`.

    Attributes:
        names: the action names, in order.
        coarse: the actions without a trajectory.
        unknown: objects whose pose is unknown after an unreadable action.
        moved: objects an action moves (the others stay at their starts).
    """

    scene: ReplayScene

    def __init__(self) -> None:
        self.coarse: list[int] = []
        self.unknown: set[str] = set()
        self.moved: set[str] = set()
        self.names: list[str] = []

    def check(self, a: int, raw: object) -> list[Violation]:
        """The violations of action ``a`` (``raw``, as read from JSON)."""
        name = str(raw.get("name", f"action {a}")) if isinstance(raw, dict) else f"action {a}"
        self.names.append(name)
        c = Collector(a, name)
        obj = raw.get("object") if isinstance(raw, dict) else None
        obj = obj if isinstance(obj, str) else None
        try:
            try:
                action = parse_plan_action(raw, a)
            except InputError as exc:
                raise PlanFormatError(str(exc).removeprefix("plan: ")) from None
            obj = action.object
            self._replay(c, a, action, name)
        except PlanFormatError as exc:
            c.add("plan", 0, "format", str(exc))
            self.unknown.add(obj if obj is not None else "")
            if obj is None or obj not in self.scene.objects:
                self.unknown.update(self.scene.objects)
        c.flush()
        return c.out

    def _replay(self, c: Collector, a: int, action: PlanAction, name: str) -> None:
        raise NotImplementedError
