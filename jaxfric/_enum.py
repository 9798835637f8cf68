"""The library's result codes and labels as `equinox.Enumeration`s, with the helpers they share.

Every outcome a result reports is an item of one enumeration here, with a message:
[`jaxfric.RESULTS`][] (integration and orbits), [`jaxfric.BASIN_LABELS`][],
[`jaxfric.CYCLE_VALIDITY`][], [`jaxfric.PORTRAIT`][], [`jaxfric.QUADRANT`][] and
[`jaxfric.MODE`][]. Large label arrays (basin maps, averaging maps, modes) stay small integer
arrays for memory; their integer codes are the enumeration's `code(...)` values, and
`from_code` / `name_of` / `message_of` translate between the two.
"""

from __future__ import annotations

import warnings
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from equinox._enum import EnumerationItem

from ._deprecated import warn_default_change, warn_deprecated


__all__ = [
    "BASIN_LABELS",
    "CYCLE_VALIDITY",
    "MODE",
    "PORTRAIT",
    "QUADRANT",
    "RESULTS",
    "EnumerationItem",
    "LegacyValidity",
    "check_throw",
    "is_item",
    "report_failures",
]


def is_item(x: Any) -> bool:
    """`x` is an item (scalar or batched) of any enumeration."""
    return isinstance(x, EnumerationItem)


class _Meta(type(eqx.Enumeration)):
    """Metaclass of the library's enumerations: item listing, integer codes, names and
    messages of (batched) items, and deprecated item names (`__aliases__`).

    A class may set `__codes__ = {name: int}`: the integer codes its label arrays use (default:
    the item index). Methods live on the metaclass because every non-dunder name in an
    enumeration's body becomes an item.
    """

    def __getattr__(cls, name: str):
        try:
            return super().__getattr__(name)
        except AttributeError:
            aliases = cls.__dict__.get("__aliases__", {})
            if name in aliases:
                new = aliases[name]
                warnings.warn(
                    f"{cls.__name__}.{name} is deprecated; use {cls.__name__}.{new} "
                    "(removed in 0.3)",
                    DeprecationWarning,
                    stacklevel=2,
                )
                return cls._name_to_item[new]
            raise

    def names(cls) -> tuple[str, ...]:
        """The item names, in index order."""
        return tuple(cls._name_to_item)

    def messages(cls) -> dict[str, str]:
        """`{name: message}` for every item."""
        return {n: cls[it] for n, it in cls._name_to_item.items()}

    def _code_table(cls) -> np.ndarray:
        codes = cls.__dict__.get("__codes__")
        if codes is None:
            return np.arange(len(cls), dtype=np.int32)
        return np.asarray([codes[n] for n in cls._name_to_item], np.int32)

    def code(cls, item) -> Any:
        """The integer code(s) of an item (an int for an unbatched concrete item, else an
        array); items of a parent enumeration (e.g. `optimistix.RESULTS`) are promoted."""
        if not is_item(item):
            raise TypeError(f"expected an item of {cls.__name__}, got {type(item).__name__}")
        if item._enumeration is not cls:
            item = cls.promote(item)
        table = cls._code_table()
        v = item._value
        if isinstance(v, jax.core.Tracer):
            return jnp.asarray(table)[v]
        out = table[np.asarray(v)]
        return int(out) if out.ndim == 0 else out

    def from_code(cls, codes) -> EnumerationItem:
        """The item(s) for integer code(s), traceable; unknown codes raise (concrete input)."""
        table = cls._code_table()
        mapping = cls.__dict__.get("__codes__")
        if mapping is None:
            idx = jnp.asarray(codes, jnp.int32)
        else:
            idx = jnp.asarray(cls._index_of(codes), jnp.int32)
        if not isinstance(idx, jax.core.Tracer):
            bad = (np.asarray(idx) < 0) | (np.asarray(idx) >= len(table))
            if np.any(bad):
                raise ValueError(
                    f"unknown {cls.__name__} code(s) {np.unique(np.asarray(codes)[bad]).tolist()}"
                    f"; codes are {dict(zip(cls.names(), table.tolist(), strict=True))}"
                )
            idx = np.asarray(idx)
        return EnumerationItem(idx, cls)

    def _index_of(cls, codes):
        """Item index of each integer code (-1 for unknown codes)."""
        table = cls._code_table()
        # concrete codes on the host: eagerly, each jnp operation would compile a kernel
        xp = jnp if isinstance(codes, jax.core.Tracer) else np
        codes = xp.asarray(codes)
        match = codes[..., None] == xp.asarray(table)
        return xp.where(match.any(-1), xp.argmax(match, -1), -1)

    def _indices(cls, x) -> np.ndarray:
        if is_item(x):
            if x._enumeration is not cls:
                x = cls.promote(x)
            return np.asarray(x._value)
        return np.asarray(cls._index_of(np.asarray(x)))

    def name_of(cls, x) -> Any:
        """Name(s) of an item or of integer code(s): a str, or nested lists for arrays
        (`None` for an unknown code)."""
        names = cls.names()
        idx = cls._indices(x)
        out = np.vectorize(lambda i: names[i] if 0 <= i < len(names) else None, otypes=[object])(
            idx
        )
        return out.item() if out.ndim == 0 else out.tolist()

    def message_of(cls, x) -> Any:
        """Message(s) of an item or of integer code(s), shaped as `name_of`."""
        msgs = [cls._index_to_message[i] for i in range(len(cls))]
        idx = cls._indices(x)
        out = np.vectorize(lambda i: msgs[i] if 0 <= i < len(msgs) else None, otypes=[object])(idx)
        return out.item() if out.ndim == 0 else out.tolist()

    # backwards compatible spellings of the old `jaxfric.RESULTS` object
    def name(cls, code) -> str:
        """Name of one item or integer code (as `name_of`; kept for the old `RESULTS.name`)."""
        return cls.name_of(code)

    def message(cls, code) -> str:
        """Message of one item or integer code (kept for the old `RESULTS.message`)."""
        return cls.message_of(code)


def _entries_doc(cls) -> None:
    """Append the entries (name, code, message) to an enumeration's docstring."""
    codes = cls._code_table()
    lines = [
        f"    - `{n}`"
        + (f": {' '.join(m.split(chr(10) * 2)[0].split())}" if m else "")
        + f" (code {c})"
        for n, c, m in zip(cls.names(), codes.tolist(), cls.messages().values(), strict=True)
    ]
    cls.__doc__ = (cls.__doc__ or "") + "\n\n    **Entries:**\n\n" + "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- integration, orbits
class RESULTS(optx.RESULTS, metaclass=_Meta):  # pyright: ignore
    """Result codes of [`jaxfric.simulate`][] and of the orbit computations
    ([`jaxfric.return_map`][], [`jaxfric.limit_cycle`][], [`jaxfric.stick_slip_cycle`][], ...),
    an `optimistix.RESULTS` subclass as diffrax's.

    `Solution.result`, `ReturnMap.result`, `LimitCycle.result` and `StickSlipCycle.result` are
    items (batched like the result); test them with `sol.result == jf.RESULTS.successful`, read
    names with `jf.RESULTS.name_of(sol.result)` and integer codes with
    `jf.RESULTS.code(sol.result)`. `RESULTS.success` is a deprecated alias of `successful`, and
    `jaxfric.ORBIT_RESULTS` of this class.
    """

    __aliases__ = {"success": "successful"}
    no_return = (
        "The orbit did not return to the section (or stick again) within `max_time`: e.g. a "
        "node-type steady state or a diverging orbit."
    )
    decayed = (
        "The stick-slip exit orbit's section amplitude decreased without sticking again: it "
        "decays to a sliding attractor, so the stick-slip cycle does not exist."
    )


_entries_doc(RESULTS)


# ----------------------------------------------------------------------------- basins
class BASIN_LABELS(eqx.Enumeration, metaclass=_Meta):  # pyright: ignore
    r"""What a basin-map trajectory converges to (as in Attractors.jl: -1 = unresolved).

    `BasinMap.labels` stays an int8 array of the codes (`STEADY_SLIDING = 1`, ...; the
    module constants `jaxfric.STEADY_SLIDING` etc. are these codes). The $k$-th stable sliding
    cycle (by increasing section amplitude, $k = 0, 1, \dots$) has code `SLIDING_CYCLE + k`;
    `from_code` maps all of them to `sliding_cycle`.
    """

    __codes__ = {
        "unresolved": -1,
        "steady_sliding": 1,
        "stick_slip": 2,
        "diverged": 3,
        "sliding_cycle": 4,
    }
    unresolved = "Not classified within the time horizon."
    steady_sliding = r"Converges to steady sliding $(\xi_S, 0)$."
    stick_slip = (
        "Ends on the stick-slip cycle (it sticks, and the orbit that leaves stick at "
        r"$(\mu(0) - 2 D V_0, V_0)$ returns to stick)."
    )
    diverged = "The state became non-finite or left every bounded region."
    sliding_cycle = (
        "Converges to a stable pure-sliding limit cycle (code SLIDING_CYCLE + k for the k-th)."
    )


def _basin_index_of(codes):
    table = BASIN_LABELS._code_table()
    xp = jnp if isinstance(codes, jax.core.Tracer) else np  # as `_index_of`
    codes = xp.asarray(codes)
    base = xp.where(codes > table[-1], table[-1], codes)
    match = base[..., None] == xp.asarray(table)
    return xp.where(match.any(-1), xp.argmax(match, -1), -1)


BASIN_LABELS._index_of = _basin_index_of
_entries_doc(BASIN_LABELS)


# ----------------------------------------------------------------------------- averaging
class CYCLE_VALIDITY(eqx.Enumeration, metaclass=_Meta):  # pyright: ignore
    """Whether an averaged limit cycle is a motion of the oscillator (`validity_code` of the
    averaging results; -1 in a map means no cycle)."""

    __codes__ = {"valid": 0, "touches_stick": 1, "outside_stick_slip": 2}
    valid = "The cycle's velocity amplitude is below V0 (inside border B1): a pure-slip motion."
    touches_stick = (
        "The cycle reaches w = 0 (between the borders B1 and B2): it is caught by stick-slip."
    )
    outside_stick_slip = "The cycle lies beyond the stick-slip cycle (beyond border B2)."


_entries_doc(CYCLE_VALIDITY)

# The strings `AveragedCycle.validity` returned before it became an item (until 0.3).
_OLD_VALIDITY = {
    "valid": "valid",
    "touches stick": "touches_stick",
    "outside": "outside_stick_slip",
}


class LegacyValidity(EnumerationItem):
    """A [`jaxfric.CYCLE_VALIDITY`][] item that, for one release, still compares equal to the
    string `AveragedCycle.validity` used to be (`"valid"`, `"touches stick"`, `"outside"`;
    with a `DeprecationWarning`). `str()` gives the item's name."""

    def __eq__(self, other):
        if isinstance(other, str):
            return _compare_old(self, other)
        return super().__eq__(other)

    def __ne__(self, other):
        if isinstance(other, str):
            return ~_compare_old(self, other)
        return super().__ne__(other)

    __hash__ = EnumerationItem.__hash__

    def __str__(self) -> str:
        return str(CYCLE_VALIDITY.name_of(self))

    def __format__(self, spec: str) -> str:
        return format(str(self), spec)


def _compare_old(item, text: str):
    warn_deprecated(
        f"comparing AveragedCycle.validity with the string {text!r} is deprecated; it is a "
        f"jaxfric.CYCLE_VALIDITY item: compare with jaxfric.CYCLE_VALIDITY."
        f"{_OLD_VALIDITY.get(text, 'valid')}",
        stacklevel=4,
    )
    name = _OLD_VALIDITY.get(text, text)
    if name not in CYCLE_VALIDITY.names():
        return np.zeros(np.shape(item._value), bool)
    return np.asarray(item._value) == CYCLE_VALIDITY.names().index(name)


class PORTRAIT(eqx.Enumeration, metaclass=_Meta):  # pyright: ignore
    r"""The type of the steady state's linearisation (`portrait_code`, `LinearStability.kind`)."""

    __codes__ = {
        "unstable_node": -2,
        "unstable_focus": -1,
        "center": 0,
        "stable_focus": 1,
        "stable_node": 2,
    }
    unstable_node = r"Unstable node ($K_1 \le -2$)."
    unstable_focus = r"Unstable focus ($-2 < K_1 < 0$)."
    center = r"Center ($K_1 = 0$)."
    stable_focus = r"Stable focus ($0 < K_1 < 2$)."
    stable_node = r"Stable node ($K_1 \ge 2$)."


_entries_doc(PORTRAIT)


class QUADRANT(eqx.Enumeration, metaclass=_Meta):  # pyright: ignore
    r"""The quadrant of the $(K_1, K_3)$ plane: the steady state's stability and the averaged
    cycle around it (`code` of the quadrant map)."""

    __codes__ = {"S_X": 0, "S_U": 1, "U_S": 2, "U_X": 3}
    S_X = r"S/x: stable steady state, no cycle ($K_1 > 0, K_3 \ge 0$)."
    S_U = r"S/U: stable steady state inside an unstable cycle ($K_1 > 0 > K_3$)."
    U_S = r"U/S: unstable steady state inside a stable cycle ($K_1 < 0 < K_3$)."
    U_X = r"U/x: unstable steady state, no cycle ($K_1 < 0, K_3 \le 0$)."


_entries_doc(QUADRANT)


# ----------------------------------------------------------------------------- stick / slip modes
class MODE(eqx.Enumeration, metaclass=_Meta):  # pyright: ignore
    """The stick/slip mode of a state (`Solution.modes`, `Solution.mode1` stay int8 arrays of
    these codes; `jaxfric.SLIP_FORWARD` etc. are the codes)."""

    __codes__ = {"slip_backward": -1, "stick": 0, "slip_forward": 1}
    slip_backward = "Slipping backward (w < 0: the mass is faster than the belt)."
    stick = "Sticking to the belt (w = 0)."
    slip_forward = "Slipping forward (w > 0: the belt is faster than the mass)."


_entries_doc(MODE)


# ----------------------------------------------------------------------------- throw=
def check_throw(throw) -> None:
    """Raise unless `throw` is `None`, `True` or `False`."""
    if throw is not None and not isinstance(throw, bool | np.bool_):
        raise TypeError(f"throw must be True, False or None, got {throw!r}")


def report_failures(
    function: str,
    result: EnumerationItem,
    throw: bool | None,
    value: Any,
    *,
    ok: tuple[str, ...] = ("successful",),
    what: str = "lane(s)",
    field: str = ".result",
    default_changes: bool = False,
    stacklevel: int = 3,
) -> Any:
    """The one `throw=` semantics of the library's solvers (as `jaxfric.simulate`).

    `result` is the (batched) item of `value`; items named in `ok` are outcomes, the others
    failures. `throw=True`: raise a `RuntimeError` with the first failure's name and message
    (under tracing: `value` wrapped with `equinox.error_if`). `throw=None`: warn when some
    element failed (a `FutureWarning` if the default becomes `True` in 0.3, else a
    `RuntimeWarning`); `throw=False`: silent. The codes stay in `field` either way.
    """
    check_throw(throw)
    if throw is False:
        return value
    enum = result._enumeration
    ok_idx = np.asarray([enum.names().index(n) for n in ok])
    if isinstance(result._value, jax.core.Tracer):
        if throw:
            failed = ~jnp.any(result._value[..., None] == ok_idx, axis=-1)
            value = eqx.error_if(value, jnp.any(failed), f"{function}: some {what} failed")
        return value
    idx = np.asarray(result._value).ravel()
    bad = idx[~np.isin(idx, ok_idx)]
    if not bad.size:
        return value
    first = enum.names()[int(bad[0])]
    text = (
        f"{function}: {bad.size} {what} failed (see {field}); first: {first}: "
        f"{enum._index_to_message[int(bad[0])].rstrip('.')}"
    )
    if throw:
        raise RuntimeError(text)
    if default_changes:
        warn_default_change(
            f"{text}; {function} will raise by default, as diffrax: pass throw=False for "
            "batches that may fail",
            stacklevel=stacklevel + 1,
        )
    else:
        warnings.warn(
            f"{text}; pass throw=False to silence this warning or throw=True to raise",
            RuntimeWarning,
            stacklevel=stacklevel,
        )
    return value
