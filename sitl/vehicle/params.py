"""The vehicle's parameter table: PX4 names where PX4 has the parameter, each bound to what flies.

Every value is a MAV_PARAM_TYPE_REAL32 (so no PX4-bytewise versus ArduPilot-cast int encoding
question arises). A set outside [min, max] or non-finite is refused: the value stays and is echoed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

NAME_LEN = 16   # PARAM_VALUE.param_id


@dataclass(frozen=True)
class Param:
    name: str
    default: float
    lo: float
    hi: float
    unit: str
    doc: str


class ParamTable:
    """Ordered parameters (the index of PARAM_VALUE is the position here) with setters that take effect."""

    def __init__(self, params: list[Param]):
        for p in params:
            if not (0 < len(p.name) <= NAME_LEN and p.lo <= p.default <= p.hi):
                raise ValueError(f"parameter {p.name!r}: bad name or default outside [{p.lo}, {p.hi}]")
        self.params = list(params)
        self.index = {p.name: i for i, p in enumerate(self.params)}
        self.values = [float(p.default) for p in self.params]
        self._setters: dict[str, list[Callable[[float], None]]] = {}

    def __len__(self) -> int:
        return len(self.params)

    def __getitem__(self, name: str) -> float:
        return self.values[self.index[name]]

    def bind(self, name: str, setter: Callable[[float], None]) -> None:
        """Call ``setter(value)`` now and at every accepted set."""
        self._setters.setdefault(name, []).append(setter)
        setter(self[name])

    def find(self, name: str | None = None, index: int = -1) -> int | None:
        """PARAM_REQUEST_READ / PARAM_SET addressing: the index by name (index −1) or by index."""
        if index is not None and index >= 0:
            return index if index < len(self.params) else None
        return self.index.get(name or "")

    def set(self, name: str, value: float) -> bool:
        """True if taken (and applied); False if unknown, non-finite or out of range."""
        i = self.index.get(name)
        if i is None or not math.isfinite(value):
            return False
        p = self.params[i]
        if not p.lo <= value <= p.hi:
            return False
        self.values[i] = float(value)
        for setter in self._setters.get(name, []):
            setter(float(value))
        return True


def param_id(raw) -> str:
    """PARAM_*.param_id as text: pymavlink gives str or bytes, NUL-padded to 16."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
