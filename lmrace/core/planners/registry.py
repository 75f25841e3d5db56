"""The planner registry: every planner comes from the ``lmrace.planners`` entry-point group.

lmrace's own planners are declared in its ``pyproject.toml``; another installed package adds
one the same way, and it then appears in ``lmrace planners`` and races like the others::

    [project.entry-points."lmrace.planners"]
    my-planner = "my_package.planner:SPEC"     # a PlannerSpec whose name is "my-planner"

An entry point that cannot be loaded, or that is not a :class:`PlannerSpec` of its own
name, is left out and reported by :func:`registry_problems`; it never breaks the others.
"""

from __future__ import annotations

import difflib
import functools
from importlib.metadata import entry_points

from lmrace.core.planners.base import PlannerSpec, UnknownPlannerError

ENTRY_POINT_GROUP = "lmrace.planners"
"""The entry-point group planners are registered in."""
CLOSE_MATCHES = 3
"""Suggestions offered for a mistyped planner name."""


@functools.cache
def _load() -> tuple[dict[str, PlannerSpec], tuple[str, ...]]:
    specs: dict[str, PlannerSpec] = {}
    problems: list[str] = []
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            spec = ep.load()
        except Exception as exc:  # a broken third-party planner must not break lmrace
            problems.append(f"{ep.name} ({ep.value}): {type(exc).__name__}: {exc}")
            continue
        if not isinstance(spec, PlannerSpec):
            problems.append(f"{ep.name} ({ep.value}): not a PlannerSpec")
        elif spec.name != ep.name:
            problems.append(f"{ep.name} ({ep.value}): the spec is named '{spec.name}'")
        elif ep.name in specs:
            problems.append(f"{ep.name} ({ep.value}): registered twice")
        else:
            specs[ep.name] = spec
    return specs, tuple(problems)


def planner_registry() -> dict[str, PlannerSpec]:
    """Every registered planner by name (loaded once per process)."""
    return dict(_load()[0])


def registry_problems() -> tuple[str, ...]:
    """One line per entry point that was left out, and why."""
    return _load()[1]


def planner_spec(name: str) -> PlannerSpec:
    """The registry entry of ``name``; an unknown name raises UnknownPlannerError."""
    registry = planner_registry()
    if name not in registry:
        close = difflib.get_close_matches(name, list(registry), n=CLOSE_MATCHES)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownPlannerError(
            f"unknown planner '{name}' (available: {', '.join(sorted(registry))}){hint}"
        )
    return registry[name]
