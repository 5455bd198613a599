"""Checks of arguments where they enter the kit (base layer: the CLI and the library's constructors share them).

Each check returns the value (converted) or raises `ValueError` naming the
argument, the value given and what is allowed, so that a wrong number never
travels on to a ZeroDivisionError, a C++ abort or a silently empty result.
A name the user types (a goal type, an agent, an aggregation...) that is not
one of the allowed ones is answered with the nearest allowed one
(`did_you_mean`, `check_choice`, `unknown_name`).
`writable_dir` raises `OutputError` (a `FloverseError`) for an output folder
that cannot be made or written.
"""
from __future__ import annotations

import difflib
import math
import numbers
import os
from pathlib import Path

from .errors import OutputError

MAX_IMAGE_SIZE = 4096   # pixels; larger renders exhaust memory long before they are useful


def positive_int(name: str, value, minimum: int = 1, maximum: int | None = None) -> int:
    """`value` as an int in [minimum, maximum]; bools and non-integral numbers are refused."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
            or value != int(value):
        raise ValueError(f"{name} must be a whole number, not {value!r}")
    v = int(value)
    if v < minimum or (maximum is not None and v > maximum):
        allowed = f"at least {minimum}" if maximum is None else f"between {minimum} and {maximum}"
        raise ValueError(f"{name} must be {allowed}, not {v}")
    return v


def seed(name: str, value) -> int:
    """A random seed: a whole number >= 0 (numpy refuses negative seeds)."""
    return positive_int(name, value, minimum=0)


def image_size(name: str, value) -> int:
    """An image width or height in pixels: 1 .. MAX_IMAGE_SIZE."""
    return positive_int(name, value, minimum=1, maximum=MAX_IMAGE_SIZE)


def finite(name: str, value, minimum: float | None = None, above: float | None = None,
           maximum: float | None = None) -> float:
    """`value` as a finite float with `value >= minimum`, `value > above` and `value <= maximum` where given."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, not {value!r}")
    v = float(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be at least {minimum:g}, not {v:g}")
    if above is not None and v <= above:
        raise ValueError(f"{name} must be greater than {above:g}, not {v:g}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be at most {maximum:g}, not {v:g}")
    return v


def nearest(value, allowed) -> str | None:
    """The allowed string closest to `value` (difflib's ratio >= 0.6, or a prefix either way), or None."""
    if not isinstance(value, str):
        return None
    names = [a for a in allowed if isinstance(a, str) and a]
    near = difflib.get_close_matches(value, names, n=1, cutoff=0.6)
    low = value.lower()
    if not near and len(low) >= 3:   # a name the value starts with, or one starting with it ("point", "pointnav")
        near = [a for a in names if len(a) >= 3 and (low.startswith(a.lower()) or a.lower().startswith(low))][:1]
    return near[0] if near else None


def did_you_mean(value, allowed) -> str:
    """" (did you mean 'x'?)" naming the allowed string closest to `value`, or "" when none is close."""
    near = nearest(value, allowed)
    return f" (did you mean {near!r}?)" if near is not None else ""


def _listed(allowed) -> str:
    return ", ".join(map(repr, allowed))


def check_choice(name: str, value, allowed) -> object:
    """`value` when it is one of `allowed`; otherwise a ValueError naming `name`, the allowed values and the nearest.

    >>> check_choice("aggregation", "average", ("mean", "sample"))
    Traceback (most recent call last):
    ...
    ValueError: aggregation must be one of 'mean', 'sample', not 'average'
    """
    allowed = tuple(allowed)
    if value not in allowed:
        raise ValueError(f"{name} must be one of {_listed(allowed)}, not {value!r}{did_you_mean(value, allowed)}")
    return value


def unknown_name(what: str, value, allowed, hint: str = "") -> ValueError:
    """The error for a name looked up in a registry: "unknown agent 'x': did you mean 'y'? Choose from ...".

    Returned, not raised, so that the caller's `raise` shows where the lookup failed; `hint` is appended
    (what else is accepted, e.g. "or a checkpoint file").
    """
    allowed = tuple(allowed)
    near = nearest(value, allowed)
    lead = f"did you mean {near!r}? Choose" if near is not None else "choose"
    tail = f" {hint}" if hint else ""
    return ValueError(f"unknown {what} {value!r}: {lead} from {_listed(allowed)}{tail}")


def check_range(name: str, value, minimum: float | None = None, maximum: float | None = None,
                above: float | None = None, integer: bool = False):
    """`value` with `minimum <= value <= maximum` and `value > above` where given, as a finite float, or as
    an int with integer=True (then `above` is not taken: give `minimum`); the error names `name`, the value
    and the range."""
    if integer:
        if above is not None:
            raise TypeError("check_range(integer=True) takes minimum, not above")
        return positive_int(name, value, minimum=-(2 ** 63) if minimum is None else int(minimum),
                            maximum=None if maximum is None else int(maximum))
    return finite(name, value, minimum=minimum, above=above, maximum=maximum)


def fraction(name: str, value) -> float:
    """A share or probability: a finite number in [0, 1]."""
    return finite(name, value, minimum=0.0, maximum=1.0)


def choices(name: str, values, allowed) -> tuple:
    """A non-empty tuple of members of `allowed` (a single string is one value, not its letters)."""
    if isinstance(values, str):
        values = (values,)
    try:
        values = tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a list of {', '.join(map(repr, allowed))}, not {values!r}") from None
    if not values:
        raise ValueError(f"{name} is empty; give at least one of {', '.join(map(repr, allowed))}")
    bad = [v for v in values if v not in tuple(allowed)]
    if bad:
        raise ValueError(f"{name}: unknown {', '.join(map(repr, bad))}; choose from {_listed(allowed)}"
                         f"{did_you_mean(bad[0], allowed)}")
    return values


def sizes(name: str, values) -> tuple[int, ...]:
    """A non-empty tuple of whole numbers >= 1 (layer widths, channel counts)."""
    try:
        values = tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a list of whole numbers >= 1, not {values!r}") from None
    if not values:
        raise ValueError(f"{name} is empty; give at least one whole number >= 1")
    return tuple(positive_int(f"{name}[{i}]", v) for i, v in enumerate(values))


def writable_dir(path, what: str = "output folder", create: bool = True) -> Path:
    """Make folder `path` (and its parents) and check that files can be written in it.

    create=False only checks, making nothing (the nearest existing folder must be writable), so that a
    command can refuse a bad output path before its real work and still write nothing when its input fails.
    Raises OutputError naming the path when it is a file, lies under a file, or is not writable.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {p} is a file, not a folder; give another path with --out (or move the file)")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"{what} {p} lies under {parent}, which is a file; give another path")
            break
    if not create:
        here = next((q for q in (p, *p.parents) if q.exists()), Path("."))
        if not os.access(here, os.W_OK | os.X_OK):
            raise OutputError(f"{what} {p} cannot be made: {here} is not writable; give a path you can write to")
        return p
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{what} {p} cannot be made ({e.strerror or e}); give a path you can write to") from e
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {p} is not writable; give a path you can write to or fix its permissions")
    return p
