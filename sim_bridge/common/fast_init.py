"""Frozen, slotted dataclasses made at the control rate without the frozen ``__init__``'s cost.

The ``__init__`` that ``dataclass(frozen=True)`` generates sets every field with
``object.__setattr__(self, name, value)``, which looks the name up on the type each time; on
this class of machine that is about 0.12 us per field, and a simulated step hands some fifty
numbers from one stage to the next in such records. :func:`fast_init` gives a frozen, slotted
dataclass an ``__init__`` that stores each field through its slot's own descriptor instead,
about three times faster per field. The signature (names, order, defaults), keyword calls and
Python's errors for a missing or unexpected argument are those of the dataclass; everything
else it generated (the frozen ``__setattr__``, ``__eq__``, ``__hash__``, ``__repr__``,
``__match_args__``, pickling) is kept as it is.

Only what this can do exactly is accepted: a frozen dataclass with slots whose fields are all
``init`` fields, without ``default_factory``, ``kw_only`` or ``__post_init__``. Anything else is
a ``TypeError`` when the class is defined, not a silent difference.
"""

from __future__ import annotations

import dataclasses
from typing import TypeVar

T = TypeVar("T", bound=type)


def fast_init(cls: T) -> T:
    """Class decorator, applied above ``@dataclass(frozen=True, slots=True)``."""
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in vars(cls):
        raise TypeError(f"fast_init needs a frozen dataclass with slots, got {cls.__qualname__}")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"fast_init cannot run {cls.__qualname__}.__post_init__")
    names: list[str] = []
    namespace: dict[str, object] = {}
    parameters: list[str] = []
    for field in dataclasses.fields(cls):
        if not field.init or field.kw_only or field.default_factory is not dataclasses.MISSING:
            raise TypeError(
                f"fast_init supports plain positional fields only: {cls.__qualname__}.{field.name}"
            )
        names.append(field.name)
        namespace[f"_set_{field.name}"] = getattr(cls, field.name).__set__
        if field.default is dataclasses.MISSING:
            parameters.append(field.name)
        else:
            namespace[f"_default_{field.name}"] = field.default
            parameters.append(f"{field.name}=_default_{field.name}")
    body = "".join(f"    _set_{name}(self, {name})\n" for name in names) or "    pass\n"
    source = f"def __init__(self, {', '.join(parameters)}):\n{body}"
    exec(source, namespace)  # code made from the field names only, as dataclasses makes its own
    init = namespace["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"  # type: ignore[attr-defined]
    init.__module__ = cls.__module__  # type: ignore[attr-defined]
    init.__doc__ = cls.__init__.__doc__  # type: ignore[misc]
    cls.__init__ = init  # type: ignore[misc]
    return cls
