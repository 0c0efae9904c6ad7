"""The base every configuration model derives from (unknown keys are errors), and the
validator that turns a mapping into the plug-in model its type key names."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError

from subsume.errors import PluginError


class StrictModel(BaseModel):
    """A frozen pydantic model that forbids unknown keys and non-finite numbers.

    No field of a robot or arena file means anything at infinity or NaN; let through,
    they end a run deep in the physics (chipmunk aborts the process on an infinite mass).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def plugin_model(registry_name: str, key: str) -> Any:
    """A before-validator that turns a mapping into the plug-in model its ``key`` names.

    The union of sensor kinds (or backends) is open: it is whatever the registry knows when
    the file is read, including kinds that ``plugins:`` modules registered. Problems inside
    the plug-in's model keep their own field paths (and so their line numbers).
    """

    def resolve(value: Any) -> Any:
        if not isinstance(value, dict):
            return value
        from subsume.schema import plugins

        registry = getattr(plugins, registry_name)
        name = value.get(key)
        if not isinstance(name, str):
            raise _located(key, "missing" if name is None else "string_type", name, "")
        try:
            cls = registry.resolve(name)
        except PluginError as exc:
            raise _located(key, "plugin", name, str(exc)) from None
        return cls.model_validate(value)

    # Read by the loader to suggest the closest key of the plug-in's model.
    resolve.plugin_registry = registry_name  # type: ignore[attr-defined]
    resolve.plugin_key = key  # type: ignore[attr-defined]
    return resolve


def _located(key: str, kind: str, value: Any, message: str) -> ValidationError:
    if kind == "missing":
        error: Any = InitErrorDetails(type="missing", loc=(key,), input=value)
    elif kind == "string_type":
        error = InitErrorDetails(type="string_type", loc=(key,), input=value)
    else:
        error = InitErrorDetails(
            type=PydanticCustomError("plugin", "{message}", {"message": message}),
            loc=(key,),
            input=value,
        )
    return ValidationError.from_exception_data("plugin", [error])


def closed_union(registry_name: str, key: str) -> Any:
    """A discriminated union of every type the registry knows now, for JSON Schema: editors
    then complete each kind's own fields (validation itself stays open to later plug-ins)."""
    from typing import Annotated, Union

    from pydantic import Field

    from subsume.schema import plugins

    registry = getattr(plugins, registry_name)
    types = []
    for name in sorted(registry.available()):
        try:
            types.append(registry.resolve(name))
        except PluginError:  # a broken third-party entry point: left out of the schema
            continue
    if len(types) == 1:
        return types[0]
    return Annotated[Union[tuple(types)], Field(discriminator=key)]  # noqa: UP007
