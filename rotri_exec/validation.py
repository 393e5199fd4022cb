"""One range check for the fields of a configuration dataclass.

Every config validates its numbers on construction (``__post_init__``) with :func:`require`,
which raises :class:`~rotri_exec.exceptions.ConfigError` naming the class, the field, the rule
and the value::

    require(self, positive=("swept_resolution", "reach_pos_tol"), non_negative=("contact_tol",))
    # ConfigError: CheckConfig: `swept_resolution` must be > 0. Got -0.1

A number here is a finite real (an int, a float or a numpy scalar; not a bool, not NaN, not
inf); a field that may be infinite (``math.inf`` turning a check off) is checked by its config.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterable

from rotri_exec.exceptions import ConfigError


def _real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


# rule name -> (test of a value, what the message says the value must be)
RULES: dict[str, tuple[Callable[[object], bool], str]] = {
    "positive": (lambda v: _real(v) and v > 0, "> 0"),
    "non_negative": (lambda v: _real(v) and v >= 0, ">= 0"),
    "unit": (lambda v: _real(v) and 0 < v < 1, "in (0, 1)"),
    "at_least_one": (lambda v: _integer(v) and v >= 1, "an integer >= 1"),
}


def require(obj, *, positive: Iterable[str] = (), non_negative: Iterable[str] = (), unit: Iterable[str] = (),
            at_least_one: Iterable[str] = ()) -> None:
    """Check the named fields of ``obj`` against their rule, in the order given.

    Args:
        obj: the configuration (its class name starts the message).
        positive: finite numbers > 0.
        non_negative: finite numbers >= 0.
        unit: finite numbers strictly between 0 and 1.
        at_least_one: integers >= 1 (not bools).
    Raises:
        ConfigError: ``"<Class>: `<field>` must be <rule>. Got <value>"`` for the first field
            that breaks its rule.
    """
    for rule, names in (("positive", positive), ("non_negative", non_negative), ("unit", unit),
                        ("at_least_one", at_least_one)):
        test, want = RULES[rule]
        for name in names:
            v = getattr(obj, name)
            if not test(v):
                raise ConfigError(f"{type(obj).__name__}: `{name}` must be {want}. Got {v}")
