"""`python`: a user's own planner class, named in the campaign file as
`planner: {name: python, target: "package.module:ClassName", kwargs: {...}}`.

The class is imported by name in every process that runs the campaign (the launcher's
pre-run check and each worker), so its module must be importable there: on PYTHONPATH,
or installed. It must fit `bridgead.interface.Planner` unchanged: `name` (str),
`privileged` (bool: True gets `Observation.ground_truth`), optional `needs_images`
(bool, default True), `reset()` and `plan(observation) -> Plan`.
"""

from __future__ import annotations

import importlib
from typing import Any

from bridgead.interface import Planner


class PlannerTargetError(ValueError):
    """A `python` planner's target that cannot be built; the message names the target."""


def load_target(target: str) -> type:
    """The class that `target` ("package.module:ClassName") names."""
    module_name, sep, attr = target.partition(":")
    if not (sep and module_name and attr):
        raise PlannerTargetError(f"planner python: target {target!r} is not 'package.module:ClassName'")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # ImportError, or whatever the module raises while importing
        raise PlannerTargetError(f"planner python: target {target!r}: cannot import module {module_name!r} "
                                 f"({type(exc).__name__}: {exc}); is it on PYTHONPATH?") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise PlannerTargetError(f"planner python: target {target!r}: module {module_name!r} has no "
                                     f"attribute {attr!r}")
        obj = getattr(obj, part)
    if not isinstance(obj, type):
        raise PlannerTargetError(f"planner python: target {target!r} is a {type(obj).__name__}, not a class")
    return obj


def protocol_problems(planner: object) -> list[str]:
    """How `planner` misses bridgead.interface.Planner (empty: it fits)."""
    problems = []
    if not isinstance(getattr(planner, "name", None), str) or not planner.name:
        problems.append("`name` is not a non-empty str")
    if not isinstance(getattr(planner, "privileged", None), bool):
        problems.append("`privileged` is not a bool")
    if hasattr(planner, "needs_images") and not isinstance(planner.needs_images, bool):
        problems.append("`needs_images` is not a bool")
    for method in ("reset", "plan"):
        if not callable(getattr(planner, method, None)):
            problems.append(f"no `{method}()` method")
    return problems


def build_python_planner(spec: dict[str, Any]) -> Planner:
    """The target class built with the spec's kwargs, checked to fit the Planner protocol."""
    target = spec.get("target")
    if not target:
        raise PlannerTargetError("planner python needs target: \"package.module:ClassName\"")
    kwargs = dict(spec.get("kwargs") or {})
    cls = load_target(target)
    try:
        planner = cls(**kwargs)
    except Exception as exc:  # TypeError for an unknown keyword, ValueError for a bad value, ...
        raise PlannerTargetError(f"planner python: target {target!r} refused kwargs {kwargs!r}: "
                                 f"{type(exc).__name__}: {exc}") from None
    problems = protocol_problems(planner)
    if problems:
        raise PlannerTargetError(f"planner python: target {target!r} does not fit the Planner protocol "
                                 f"(bridgead.interface.Planner): {'; '.join(problems)}")
    return planner


def unavailable_reason(spec: dict[str, Any]) -> str | None:
    """Why the spec's planner cannot be built here (None: it can). Builds it once."""
    try:
        build_python_planner(spec)
    except PlannerTargetError as exc:
        return str(exc)
    return None
