"""The one deprecation mechanism: renamed public names, renamed keywords and changed defaults.

Every renamed or privatised name keeps working for one release with a `DeprecationWarning`:

- old module attributes through a module-level `__getattr__` made by `module_getattr` (so old
  names cost nothing at import and are absent from `dir()` and the API reference);
- old keyword arguments through the decorator `renamed_kwargs(old="new")` (both given: a
  `TypeError` naming both);
- old values of a keyword (a solver name, a device count, ...) through `warn_deprecated`;
- a default that changes (`simulate(throw=)`) through `warn_default_change`.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any


REMOVED_IN = "0.3"


def warn_deprecated(message: str, *, stacklevel: int = 3) -> None:
    """Emit the `DeprecationWarning` `message (removed in 0.3)`."""
    warnings.warn(f"{message} (removed in {REMOVED_IN})", DeprecationWarning, stacklevel=stacklevel)


def warn_default_change(message: str, *, stacklevel: int = 3) -> None:
    """Emit the `FutureWarning` `message` for a default that changes in 0.3 (shown to end users,
    unlike a `DeprecationWarning`, because it is about results, not names)."""
    warnings.warn(
        f"{message} (the default changes in {REMOVED_IN})", FutureWarning, stacklevel=stacklevel
    )


def module_getattr(module: str, aliases: dict[str, tuple[Any, str]]) -> Callable[[str], Any]:
    """A module-level `__getattr__` serving deprecated names.

    `aliases` maps an old name to `(object, replacement)`, where `replacement` is the text after
    "use" in the warning (the new public name, or what to do instead).
    """

    def __getattr__(name: str) -> Any:
        try:
            obj, replacement = aliases[name]
        except KeyError:
            raise AttributeError(f"module {module!r} has no attribute {name!r}") from None
        warn_deprecated(f"{module}.{name} is deprecated; use {replacement}")
        return obj

    return __getattr__


def renamed_kwargs(**old_to_new: str) -> Callable[[Callable], Callable]:
    """Decorator mapping deprecated keyword arguments to their new names.

    `@renamed_kwargs(t_max="max_time")`: a call with `t_max=` warns and passes `max_time=`; a
    call with both raises a `TypeError` naming both.
    """

    def decorate(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            for old, new in old_to_new.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(
                            f"{fn.__name__}() got both {old}= (deprecated) and {new}=; "
                            f"pass only {new}="
                        )
                    warn_deprecated(
                        f"{fn.__name__}({old}=) is deprecated; use {fn.__name__}({new}=)"
                    )
                    kwargs[new] = kwargs.pop(old)
            return fn(*args, **kwargs)

        return wrapper

    return decorate
