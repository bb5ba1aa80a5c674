"""The External Knowledge Graph: directional correlations P(c_i | c_j) between categories.

Reading of Eq. 4 (the paper's index notation is ambiguous). Let psi(a, b) be the symmetric
total weight of the relations between objects of category a and objects of category b (nearby
pairs, see :mod:`dgn_ros.core.ekg_builder`). We read

    P(c_i | c_j) = (psi(c_i, c_j) + alpha) / sum_k (psi(c_k, c_j) + alpha)

i.e. "of all the relation weight that category c_j takes part in, the share that goes to c_i":
the normalisation runs over the *first* (predicted) index for a fixed conditioning category c_j,
so that P( . | c_j) is a probability distribution over categories. (The literal subscript of
Eq. 4, sum_k psi(w_ik), would normalise over the conditioning index instead; that yields
P(c_j | c_i) in the usual sense and contradicts the paper's own example.) With this reading the
example holds: a bookcase takes part in few relations besides books, so P(book | bookcase) is
large, while books are also near desks and pens, so P(bookcase | book) is smaller. ``alpha``
(``ekg.smoothing``) is a pseudo-weight that keeps unseen pairs above zero and gives a category
without any relation a uniform row, so there is never a NaN and never a value above 1.

Storage: ``matrix[j, i] = P(c_i | c_j)``; row j (the conditioning category) sums to 1.

File format (JSON, UTF-8), version 1::

    {"format": "dgn_ros.ekg", "version": 1,
     "categories": [N unique AI2-THOR types],
     "matrix": [[N floats] * N],          # matrix[j][i] = P(categories[i] | categories[j])
     "source": {...},                      # where the prior came from (file, sha256, rooms)
     "parameters": {...},                  # the builder's parameters
     "updates": {"count": int, "instance_counts": {category: int}},   # online updates (III-A.4)
     "room_types": {"types": [T names], "counts": [[T numbers] * N]}}  # optional, see below

``room_types`` (optional; :mod:`dgn_ros.core.room_types`): how many instances of each category
the source rooms hold per room type, for ``decision.frontier_room_weight_m``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping

import numpy as np

from dgn_ros.core.atomic_io import write_json_atomic
from dgn_ros.core.room_types import RoomTypeFormatError, RoomTypePrior
from dgn_ros.paths import config_dir

if TYPE_CHECKING:  # pragma: no cover
    from dgn_ros.core.ikg import InternalKnowledgeGraph

EKG_FORMAT = "dgn_ros.ekg"
EKG_VERSION = 1
DEFAULT_EKG_NAME = "ekg.json"
ROW_SUM_TOLERANCE = 1e-6


class EKGFormatError(ValueError):
    """An EKG file or matrix is invalid; the message names the file and the field."""


def default_ekg_path() -> Path:
    """``config/ekg.json``, the prior shipped with the package (built by ``dgn-build-ekg``)."""
    return config_dir() / DEFAULT_EKG_NAME


def normalise_columns_to_rows(psi: np.ndarray, smoothing: float) -> np.ndarray:
    """Eq. 4: the conditional matrix ``M[j, i] = P(c_i | c_j)`` from symmetric weights ``psi``.

    ``psi[i, j]`` is the relation weight between categories i and j. Each row j of the result is
    ``(psi[:, j] + alpha) / sum_k (psi[k, j] + alpha)``.
    """
    psi = np.asarray(psi, dtype=np.float64)
    if psi.ndim != 2 or psi.shape[0] != psi.shape[1]:
        raise EKGFormatError(f"relation weights must be a square matrix, got shape {psi.shape}")
    if not np.all(np.isfinite(psi)) or np.any(psi < 0):
        raise EKGFormatError("relation weights must be finite and non-negative")
    if smoothing <= 0:
        raise EKGFormatError(f"smoothing must be > 0, got {smoothing}")
    cond = psi.T + smoothing  # row j holds psi(c_i, c_j) for all i
    return cond / cond.sum(axis=1, keepdims=True)


class ExternalKnowledgeGraph:
    """Categories and the conditional matrix ``P(c_i | c_j)`` (Eq. 4), with online updates.

    Unknown categories are handled without errors: ``prob`` of an unknown predicted category is
    0, and an unknown conditioning category gives the uniform prior ``1 / N``.
    """

    def __init__(self, categories: Iterable[str], matrix: np.ndarray,
                 source: dict[str, Any] | None = None,
                 parameters: dict[str, Any] | None = None,
                 updates: dict[str, Any] | None = None, *, where: str = "<memory>",
                 room_types: RoomTypePrior | None = None):
        cats = list(categories)
        matrix = np.array(matrix, dtype=np.float64)
        _validate(cats, matrix, where)
        self.categories: list[str] = cats
        self.index: dict[str, int] = {c: i for i, c in enumerate(cats)}
        self.matrix: np.ndarray = matrix
        self.source: dict[str, Any] = dict(source or {})
        self.parameters: dict[str, Any] = dict(parameters or {})
        upd = dict(updates or {})
        self.updates: dict[str, Any] = {"count": int(upd.get("count", 0)),
                                        "instance_counts": dict(upd.get("instance_counts", {}))}
        #: the source rooms' instances per room type (None: a file built without them)
        self.room_types: RoomTypePrior | None = room_types

    def __len__(self) -> int:
        return len(self.categories)

    def __contains__(self, category: object) -> bool:
        return category in self.index

    def prob(self, c_i: str, c_j: str) -> float:
        """P(c_i | c_j): the chance of finding an object of category c_i near one of c_j."""
        j = self.index.get(c_j)
        i = self.index.get(c_i)
        if i is None:
            return 0.0
        if j is None:
            return 1.0 / len(self.categories)
        return float(self.matrix[j, i])

    def priors_for(self, target: str) -> dict[str, float]:
        """The distribution P(c | target) over all categories (uniform for an unknown target)."""
        j = self.index.get(target)
        if j is None:
            u = 1.0 / len(self.categories)
            return {c: u for c in self.categories}
        row = self.matrix[j]
        return {c: float(row[i]) for i, c in enumerate(self.categories)}

    def set_row(self, target: str, priors: Mapping[str, float]) -> int:
        """Replace the row P(· | target) with ``priors`` (normalised to sum 1; categories not
        named get 0, names this EKG does not know are ignored). Why: a navigator takes the
        current row of a remote EKG (ekg_node's online-updated one) for its goal. Returns how
        many of the given categories were known; ValueError for an unknown target, a negative
        or non-finite value, or a row with nothing left."""
        j = self.index.get(target)
        if j is None:
            raise ValueError(f"EKG: unknown target category {target!r}")
        row = np.zeros(len(self.categories))
        known = 0
        for category, p in priors.items():
            p = float(p)
            if not math.isfinite(p) or p < 0:
                raise ValueError(f"EKG row {target}: P({category}) = {p} is not a probability")
            i = self.index.get(category)
            if i is not None:
                row[i], known = p, known + 1
        if row.sum() <= 0:
            raise ValueError(f"EKG row {target}: no known category with a positive probability")
        self.matrix[j] = row / row.sum()
        return known

    def top(self, target: str, k: int = 5) -> list[tuple[str, float]]:
        """The k categories most likely near ``target``, best first."""
        pri = self.priors_for(target)
        return sorted(pri.items(), key=lambda kv: (-kv[1], kv[0]))[:k]

    # ---- online update (Sec. III-A.4) -------------------------------------------------------

    def update_from_ikg(self, ikg: "InternalKnowledgeGraph", rate: float,
                        neighbour_radius_m: float | None = None,
                        smoothing: float | None = None) -> list[str]:
        """Blend the correlations seen in one IKG into the prior; returns the updated rows.

        Same-category instances of the IKG are merged and counted; every reachability edge
        (u, v) adds ``(1 - d/r) * (1 - o)`` to psi(c_u, c_v), the builder's linear kernel
        damped by the obstacle fraction ``o`` of Eq. 3 (an edge through clutter relates the two
        objects less). The observed matrix is normalised like Eq. 4, and every row whose
        category took part in at least one relation is blended:
        ``P <- rate * P_ikg + (1 - rate) * P_old`` (a convex combination, so rows remain
        distributions). Categories unknown to the EKG are ignored.
        """
        if not 0.0 <= rate <= 1.0 or math.isnan(rate):
            raise ValueError(f"update rate must be in [0, 1], got {rate}")
        radius = float(neighbour_radius_m if neighbour_radius_m is not None
                       else self.parameters.get("neighbour_radius_m", 1.5))
        alpha = float(smoothing if smoothing is not None
                      else self.parameters.get("smoothing", 0.01))
        n = len(self.categories)
        psi = np.zeros((n, n), dtype=np.float64)
        counts = self.updates["instance_counts"]
        for _, data in ikg.graph.nodes(data=True):
            cat = data["category"]
            if cat in self.index:
                counts[cat] = int(counts.get(cat, 0)) + 1
        for u, v, e in ikg.graph.edges(data=True):
            cu = self.index.get(ikg.graph.nodes[u]["category"])
            cv = self.index.get(ikg.graph.nodes[v]["category"])
            if cu is None or cv is None:
                continue
            d = float(e["distance"])
            if d > radius:
                continue
            w = (1.0 - d / radius) * (1.0 - float(e["obstacle_fraction"]))
            if w <= 0:
                continue
            psi[cu, cv] += w
            if cu != cv:
                psi[cv, cu] += w
        seen = np.flatnonzero(psi.sum(axis=0) > 0)
        if seen.size == 0:
            return []
        observed = normalise_columns_to_rows(psi, alpha)
        self.matrix[seen] = rate * observed[seen] + (1.0 - rate) * self.matrix[seen]
        self.matrix[seen] /= self.matrix[seen].sum(axis=1, keepdims=True)
        self.updates["count"] += 1
        return [self.categories[j] for j in seen]

    # ---- files ------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        out = {
            "format": EKG_FORMAT,
            "version": EKG_VERSION,
            "categories": list(self.categories),
            "matrix": [[float(x) for x in row] for row in self.matrix],
            "source": self.source,
            "parameters": self.parameters,
            "updates": {"count": self.updates["count"],
                        "instance_counts": dict(sorted(self.updates["instance_counts"].items()))},
        }
        if self.room_types is not None:
            out["room_types"] = self.room_types.to_dict(self.categories)
        return out

    def save(self, path: str | os.PathLike) -> Path:
        """Write the graph atomically (temp file + fsync + rename); returns the path."""
        write_json_atomic(path, self.to_dict())
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike | None = None) -> "ExternalKnowledgeGraph":
        """Read and validate an EKG file (default :func:`default_ekg_path`)."""
        path = Path(path) if path is not None else default_ekg_path()
        where = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError as exc:
            raise EKGFormatError(f"{where}: EKG file not found; build it with dgn-build-ekg "
                                 f"(python -m dgn_ros.core.ekg_builder)") from exc
        except (OSError, UnicodeDecodeError) as exc:
            raise EKGFormatError(f"{where}: cannot read EKG file ({exc})") from exc
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise EKGFormatError(f"{where}: not valid JSON (damaged file?): {exc}") from exc
        return cls.from_dict(data, where=where)

    @classmethod
    def from_dict(cls, data: Any, where: str = "<dict>") -> "ExternalKnowledgeGraph":
        if not isinstance(data, dict):
            raise EKGFormatError(f"{where}: top level must be an object")
        if data.get("format") != EKG_FORMAT:
            raise EKGFormatError(f"{where}: field 'format' must be {EKG_FORMAT!r}, "
                                 f"got {data.get('format')!r}")
        version = data.get("version")
        if version != EKG_VERSION:
            raise EKGFormatError(f"{where}: field 'version' is {version!r}, this code reads "
                                 f"version {EKG_VERSION}; rebuild the file with dgn-build-ekg")
        for key in ("categories", "matrix"):
            if key not in data:
                raise EKGFormatError(f"{where}: missing field {key!r}")
        cats = data["categories"]
        if not isinstance(cats, list) or not all(isinstance(c, str) and c for c in cats):
            raise EKGFormatError(f"{where}: field 'categories' must be a list of names")
        raw = data["matrix"]
        if not isinstance(raw, list) or not all(isinstance(r, list) for r in raw):
            raise EKGFormatError(f"{where}: field 'matrix' must be a list of rows")
        if any(len(r) != len(cats) for r in raw) or len(raw) != len(cats):
            raise EKGFormatError(f"{where}: field 'matrix' must be {len(cats)} x {len(cats)}")
        try:
            matrix = np.array(raw, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise EKGFormatError(f"{where}: field 'matrix' holds a non-number ({exc})") from exc
        for key in ("source", "parameters", "updates"):
            if key in data and not isinstance(data[key], dict):
                raise EKGFormatError(f"{where}: field {key!r} must be an object")
        room_types = None
        if "room_types" in data:
            try:
                room_types = RoomTypePrior.from_dict(data["room_types"], cats, where)
            except RoomTypeFormatError as exc:
                raise EKGFormatError(str(exc)) from exc
        return cls(cats, matrix, data.get("source"), data.get("parameters"),
                   data.get("updates"), where=where, room_types=room_types)


def _validate(cats: list[str], matrix: np.ndarray, where: str) -> None:
    if len(cats) == 0:
        raise EKGFormatError(f"{where}: field 'categories' is empty")
    if len(set(cats)) != len(cats):
        dup = sorted({c for c in cats if cats.count(c) > 1})[0]
        raise EKGFormatError(f"{where}: field 'categories' lists {dup!r} twice")
    n = len(cats)
    if matrix.shape != (n, n):
        raise EKGFormatError(f"{where}: field 'matrix' has shape {matrix.shape}, "
                             f"expected ({n}, {n})")
    if not np.all(np.isfinite(matrix)):
        raise EKGFormatError(f"{where}: field 'matrix' contains NaN or infinity")
    if np.any(matrix < 0) or np.any(matrix > 1):
        raise EKGFormatError(f"{where}: field 'matrix' has a value outside [0, 1]")
    sums = matrix.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOLERANCE)
    if bad.size:
        j = int(bad[0])
        raise EKGFormatError(f"{where}: field 'matrix' row {j} ({cats[j]}) sums to "
                             f"{sums[j]:.9f}, not 1")
