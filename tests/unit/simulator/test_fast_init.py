"""A ``fast_init`` record is the dataclass it decorates, built faster: same calls, same errors."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from sim_bridge.common.fast_init import fast_init


@dataclasses.dataclass(frozen=True, slots=True)
class Plain:
    x_m: float
    y_m: float
    label: str = "p"


@fast_init
@dataclasses.dataclass(frozen=True, slots=True)
class Fast:
    x_m: float
    y_m: float
    label: str = "p"


def test_builds_the_same_record_positionally_by_keyword_and_with_defaults() -> None:
    for args, kwargs in [((1.0, 2.0), {}), ((1.0,), {"y_m": 2.0}), ((), {"y_m": 2.0, "x_m": 1.0})]:
        fast, plain = Fast(*args, **kwargs), Plain(*args, **kwargs)
        assert dataclasses.astuple(fast) == dataclasses.astuple(plain) == (1.0, 2.0, "p")
    assert Fast(1.0, 2.0, "q").label == "q"
    assert repr(Fast(1.0, 2.0)) == "Fast(x_m=1.0, y_m=2.0, label='p')"


def test_keeps_equality_hash_matching_and_pickling() -> None:
    a, b = Fast(1.0, 2.0), Fast(1.0, 2.0)
    assert a == b and hash(a) == hash(b) and a != Fast(1.0, 3.0)
    match a:
        case Fast(x, y, label):
            assert (x, y, label) == (1.0, 2.0, "p")
    assert pickle.loads(pickle.dumps(a)) == a


def test_stays_frozen_and_slotted() -> None:
    a = Fast(1.0, 2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.x_m = 5.0  # type: ignore[misc]
    with pytest.raises((AttributeError, TypeError)):
        a.z_m = 5.0  # type: ignore[attr-defined]
    assert not hasattr(a, "__dict__")


def test_bad_calls_fail_as_the_dataclass_fails() -> None:
    for args, kwargs in [((1.0,), {}), ((1.0, 2.0, "a", "b"), {}), ((1.0, 2.0), {"z_m": 0.0})]:
        with pytest.raises(TypeError):
            Plain(*args, **kwargs)
        with pytest.raises(TypeError):
            Fast(*args, **kwargs)
    with pytest.raises(TypeError):
        Fast(1.0, 2.0, x_m=3.0)  # the same argument twice


def test_refuses_what_it_cannot_reproduce() -> None:
    with pytest.raises(TypeError, match="frozen dataclass with slots"):

        @fast_init
        @dataclasses.dataclass(frozen=True)
        class NoSlots:
            x: float

    with pytest.raises(TypeError, match="frozen dataclass with slots"):

        @fast_init
        @dataclasses.dataclass(slots=True)
        class NotFrozen:
            x: float

    with pytest.raises(TypeError, match="__post_init__"):

        @fast_init
        @dataclasses.dataclass(frozen=True, slots=True)
        class Checked:
            x: float

            def __post_init__(self) -> None:
                pass

    with pytest.raises(TypeError, match="plain positional fields"):

        @fast_init
        @dataclasses.dataclass(frozen=True, slots=True)
        class Factory:
            x: list[float] = dataclasses.field(default_factory=list)
