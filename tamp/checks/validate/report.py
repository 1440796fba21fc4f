"""What a validation reports: :class:`Violation`, :class:`ValidationReport` and the
per-action collector that groups dense hits into one violation per run."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

__all__ = [
    "VIOLATION_KINDS",
    "Violation",
    "ValidationReport",
    "Collector",
    "ArmCollector",
    "PlanFormatError",
    "sort_violations",
]

#: Violation kinds, in the order reports list them.
VIOLATION_KINDS = (
    "format",
    "order",
    "start",
    "times",
    "keypose",
    "joint-limit",
    "arm-speed",
    "finger-speed",
    "self-collision",
    "collision",
    "object-collision",
    "object-teleport",
    "arm-collision",
    "handover",
    "grasp-width",
    "unstable-release",
    "goal",
)


class PlanFormatError(Exception):
    """A missing, malformed or inconsistent plan field (becomes a ``format`` violation)."""


@dataclass(frozen=True)
class Violation:
    """One thing wrong with a plan.

    Attributes:
        action: index of the action (``-1`` for the plan as a whole).
        action_name: its name.
        segment: where: ``"3->4 free"`` (key pose 3 to 4, trajectory segment kind),
            ``"3->4 coarse"`` (key poses only), ``"keypose 3 (grasp)"``, ``"start"``, ``"end"``.
        index: trajectory waypoint index (for interpolated states: the waypoint the
            interpolation starts from; the detail gives the fraction), or key pose index.
        kind: one of :data:`VIOLATION_KINDS`.
        detail: what failed, naming the bodies involved.
        arm: a plan of several arms: the arm the violation is about (None: the plan's one
            arm, or no arm in particular).
    """

    action: int
    action_name: str
    segment: str
    index: int
    kind: str
    detail: str
    arm: str | None = None

    def line(self) -> str:
        """``action 0 (pick a) | 3->4 free | 57 | collision | panda_link6 vs table``."""
        who = f"action {self.action} ({self.action_name})" if self.action >= 0 else "plan"
        return f"{who} | {self.segment} | {self.index} | {self.kind} | {self.detail}"

    def to_json(self) -> dict:
        out = {
            "action": self.action,
            "action_name": self.action_name,
            "segment": self.segment,
            "index": self.index,
            "kind": self.kind,
            "detail": self.detail,
        }
        if self.arm is not None:
            out["arm"] = self.arm
        return out


def sort_violations(violations: list[Violation]) -> tuple[Violation, ...]:
    """Grouped by action (the plan as a whole first), then by kind, then by index."""
    order = {k: i for i, k in enumerate(VIOLATION_KINDS)}
    return tuple(sorted(violations, key=lambda v: (v.action, order.get(v.kind, 99), v.index)))


@dataclass(frozen=True)
class ValidationReport:
    """The result of :func:`tamp.checks.validate.validate_plan`.

    Attributes:
        ok: no violation.
        violations: every violation, grouped by action then kind.
        n_states_checked: robot states collision-checked (waypoints and interpolated states).
        motion_checked: every action had a trajectory (else its key poses were replayed as a
            coarse joint-space path).
        coarse_actions: indices of the actions replayed from their key poses only.
        elapsed_s: wall time of the validation, seconds.
        cached: the report of the same plan validated before (:mod:`tamp.core.verdicts`), not of
            a replay now.
        states_per_arm: a plan of several arms: per arm, the checked states it moves into or
            stands at one of its key poses in (every state checks every arm; None for a plan
            of one arm).
    """

    ok: bool
    violations: tuple[Violation, ...]
    n_states_checked: int
    motion_checked: bool
    coarse_actions: tuple[int, ...] = ()
    elapsed_s: float = 0.0
    cached: bool = False
    states_per_arm: Mapping[str, int] | None = None

    @property
    def states_per_second(self) -> float:
        return self.n_states_checked / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def kinds(self) -> set[str]:
        """The violation kinds present."""
        return {v.kind for v in self.violations}

    def summary(self) -> str:
        """A header line, then one line per violation (grouped by action, then kind)."""
        note = ""
        if not self.motion_checked:
            acts = ", ".join(str(a) for a in self.coarse_actions)
            note = f" (key poses only, no trajectory: action {acts}; motion_checked=False)"
        if self.states_per_arm is not None:
            moving = ", ".join(f"{a} moving in {n}" for a, n in self.states_per_arm.items())
            note = f" ({moving}){note}"
        if self.ok:
            return f"valid: {self.n_states_checked} states checked{note}"
        head = (
            f"invalid: {len(self.violations)} violation(s), "
            f"{self.n_states_checked} states checked{note}"
        )
        return "\n".join([head, *(v.line() for v in self.violations)])

    def to_json(self) -> dict:
        out = {
            "ok": self.ok,
            "n_states_checked": self.n_states_checked,
            "motion_checked": self.motion_checked,
            "coarse_actions": list(self.coarse_actions),
            "elapsed_s": self.elapsed_s,
            "violations": [v.to_json() for v in self.violations],
        }
        if self.states_per_arm is not None:
            out["states_per_arm"] = dict(self.states_per_arm)
        return out


@dataclass
class Collector:
    """The violations of one action; dense hits of the same (segment, kind, bodies) become
    one violation naming where the run starts and how many states it spans."""

    action: int
    name: str
    out: list[Violation] = field(default_factory=list)
    # dense hits: (segment, kind, detail key, arm) -> list of (state, waypoint, t)
    runs: dict[tuple[str, str, str, str | None], list[tuple[int, int, float]]] = field(
        default_factory=dict
    )

    def add(self, segment: str, index: int, kind: str, detail: str, arm: str | None = None) -> None:
        self.out.append(Violation(self.action, self.name, segment, int(index), kind, detail, arm))

    def hit(
        self,
        segment: str,
        kind: str,
        key: str,
        state: int,
        waypoint: int,
        t: float,
        arm: str | None = None,
    ) -> None:
        self.runs.setdefault((segment, kind, key, arm), []).append((state, waypoint, t))

    def flush(self) -> None:
        """One violation per (segment, kind, bodies): where it starts, how many states."""
        for (segment, kind, key, arm), hits in self.runs.items():
            _, w0, t0 = hits[0]
            _, w1, t1 = hits[-1]
            where = f"at waypoint {w0}" if t0 == 0.0 else f"{t0:.2f} of the way from waypoint {w0}"
            if len(hits) > 1:
                where += f"; {len(hits)} states up to waypoint {w1 + (t1 > 0.0)}"
            self.add(segment, w0, kind, f"{key} ({where})", arm)
        self.runs.clear()


class ArmCollector(Collector):
    """A view of a :class:`Collector` whose violations name ``arm`` (the checks written for
    one arm, run per arm of a plan of several)."""

    def __init__(self, parent: Collector, arm: str) -> None:
        super().__init__(parent.action, parent.name)
        self.parent = parent
        self.arm = arm

    def add(self, segment: str, index: int, kind: str, detail: str, arm: str | None = None) -> None:
        self.parent.add(segment, index, kind, f"{self.arm}: {detail}", arm or self.arm)

    def hit(
        self,
        segment: str,
        kind: str,
        key: str,
        state: int,
        waypoint: int,
        t: float,
        arm: str | None = None,
    ) -> None:
        self.parent.hit(segment, kind, f"{self.arm}: {key}", state, waypoint, t, arm or self.arm)
