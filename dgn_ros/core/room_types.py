"""Which kind of room a goal stands in, and which kind of room a place of the map is.

An extension of the EKG, not in the paper. The EKG's P(c_i | c_target) relates objects within
``ekg.neighbour_radius_m`` of each other, and most goal categories have one category or none
above tau: most of a search follows the plain nearest frontier. On dev-D a third of the
successes' driving (2,670 of 8,030 m) was in rooms of another kind than the goal's, neither the
start's nor a living room. The EKG's own source rooms also say in which kind of room each
category stands: the 120 iTHOR rooms are 30 kitchens, 30 living rooms, 30 bedrooms and 30
bathrooms.

* ``P(t | c)``: the share of the category's instances in the source rooms that stand in rooms
  of type t, smoothed by ``smoothing`` per type (every type has the same number of rooms, so
  the prior over types is uniform);
* the goal's room type ``q(t)`` and a place's, from the categories seen there, combine their
  categories' distributions by naive Bayes: ``P(t | c_1..c_n) ~ prod_k P(t | c_k)`` (the goal
  category and the goal image's other objects; the instances near a frontier);
* the *room affinity* of a place is ``log(sum_t P(t | place) q(t) / mean_t q(t))``: 0 where
  nothing is known (the uniform prior), above 0 where the goal's kind of room is likely, below
  where another kind is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

#: affinities are clipped to this: a place is at most this (natural log) for or against
AFFINITY_LIMIT = 3.0


class RoomTypeFormatError(ValueError):
    """The room-type counts are malformed; the message names the field."""


@dataclass
class RoomTypePrior:
    """Instances of each category per room type in the EKG's source rooms."""

    types: tuple[str, ...]
    counts: dict[str, np.ndarray]
    smoothing: float = 0.5

    def __post_init__(self) -> None:
        self.types = tuple(self.types)
        if not self.types or len(set(self.types)) != len(self.types):
            raise RoomTypeFormatError("room types must be a non-empty list of distinct names")
        if not self.smoothing > 0:
            raise RoomTypeFormatError(f"room-type smoothing must be > 0, got {self.smoothing}")
        clean = {}
        for category, row in self.counts.items():
            row = np.asarray(row, dtype=np.float64).reshape(-1)
            if row.shape != (len(self.types),) or not np.all(np.isfinite(row)) or \
                    np.any(row < 0):
                raise RoomTypeFormatError(
                    f"room-type counts of {category!r} must be {len(self.types)} "
                    f"non-negative numbers, got {row.tolist()}")
            clean[category] = row
        self.counts = clean
        self._dist = {c: (row + self.smoothing) / (row + self.smoothing).sum()
                      for c, row in clean.items()}

    def distribution(self, category: str) -> np.ndarray | None:
        """P(t | category) over :attr:`types`; None for a category the source rooms lack."""
        return self._dist.get(category)

    def log_distribution(self, category: str) -> np.ndarray:
        """log P(t | category); 0s (no evidence) for a category the source rooms lack."""
        d = self._dist.get(category)
        return np.log(d) if d is not None else np.zeros(len(self.types))

    def posterior(self, categories: Iterable[str]) -> np.ndarray:
        """P(t | categories) by naive Bayes over the known categories (uniform with none)."""
        log = np.zeros(len(self.types))
        for c in categories:
            log += self.log_distribution(c)
        return posterior_from_log(log)

    def affinity(self, goal_types: np.ndarray, categories: Iterable[str]) -> float:
        """``log(sum_t P(t | categories) q(t) / mean_t q(t))`` for the goal's room type
        distribution ``q`` (``goal_types``), within +-:data:`AFFINITY_LIMIT`."""
        return affinity_from_posterior(self.posterior(categories), goal_types)

    # ---- files ------------------------------------------------------------------------------

    def to_dict(self, categories: Sequence[str]) -> dict[str, Any]:
        """``{"types": [...], "counts": [[per type] per category]}`` in ``categories``' order
        (0s for a category without counts)."""
        zero = [0] * len(self.types)
        return {"types": list(self.types),
                "counts": [[int(v) if float(v).is_integer() else float(v)
                            for v in self.counts.get(c, zero)] for c in categories]}

    @classmethod
    def from_dict(cls, data: Any, categories: Sequence[str], where: str = "<dict>"
                  ) -> "RoomTypePrior":
        """The inverse of :meth:`to_dict`; RoomTypeFormatError naming the field."""
        if not isinstance(data, Mapping):
            raise RoomTypeFormatError(f"{where}: field 'room_types' must be an object")
        types, counts = data.get("types"), data.get("counts")
        if not isinstance(types, list) or not all(isinstance(t, str) and t for t in types):
            raise RoomTypeFormatError(f"{where}: field 'room_types.types' must be a list of "
                                      f"names")
        if not isinstance(counts, list) or len(counts) != len(categories):
            raise RoomTypeFormatError(f"{where}: field 'room_types.counts' must hold one row "
                                      f"per category ({len(categories)})")
        rows = {}
        for c, row in zip(categories, counts):
            if not isinstance(row, list) or len(row) != len(types) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in row):
                raise RoomTypeFormatError(f"{where}: field 'room_types.counts' row of {c!r} "
                                          f"must be {len(types)} numbers")
            if any(row):
                rows[c] = np.array(row, dtype=np.float64)
        try:
            return cls(tuple(types), rows)
        except RoomTypeFormatError as exc:
            raise RoomTypeFormatError(f"{where}: {exc}") from exc


def posterior_from_log(log: np.ndarray) -> np.ndarray:
    """The distribution whose logs are ``log`` up to a constant."""
    p = np.exp(log - log.max())
    return p / p.sum()


def affinity_from_posterior(place_types: np.ndarray, goal_types: np.ndarray) -> float:
    """``log(sum_t P(t | place) q(t) / mean_t q(t))``, within +-:data:`AFFINITY_LIMIT`."""
    q = np.asarray(goal_types, dtype=np.float64)
    a = float(np.asarray(place_types, dtype=np.float64) @ q)
    value = math.log(max(a, 1e-12) / float(q.mean()))
    return max(-AFFINITY_LIMIT, min(AFFINITY_LIMIT, value))


def room_type_counts(rooms: Sequence[Sequence[Mapping[str, Any]]], room_types: Sequence[str],
                     types: Sequence[str], exclude: Iterable[str] = ()) -> dict[str, np.ndarray]:
    """Instances of each ``objectType`` per room type (columns in ``types``' order),
    ``room_types[k]`` being the type of ``rooms[k]``."""
    col = {t: i for i, t in enumerate(types)}
    skip = set(exclude)
    out: dict[str, np.ndarray] = {}
    for room, t in zip(rooms, room_types):
        for obj in room:
            c = obj.get("objectType")
            if not isinstance(c, str) or c in skip:
                continue
            out.setdefault(c, np.zeros(len(types)))[col[t]] += 1
    return out
