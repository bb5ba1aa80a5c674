"""The Internal Knowledge Graph: observed instances and their reachability (Sec. III-A.1/2).

Nodes are instances with category, map-frame position, the external feature F_ext (Eq. 1-2),
the internal feature F_int (keypoints + descriptors), the recognition count sigma (Eq. 6), the
last-seen time and a visited flag. Edges connect reachable instances with the weight of Eq. 3.

Association of a new observation with an existing node (the paper: "first classified by label,
and the Euclidean distance of F_ext is measured. Then, the matching degree of F_int is
assessed"): same category; position within ``ikg.position_gate_m`` (we have metric positions,
so this cheap gate keeps the cost flat in the graph size); F_ext distance at most
``ikg.fext_max_distance``; and, when both carry keypoints and the node is farther than
``ikg.merge_radius_m``, at least ``min_keypoint_matches`` matches with a match degree of at
least ``min_match_degree`` (keypoints depend on the viewpoint, so within the merge radius the
metric position decides; beyond it they tell two nearby instances of one category apart).
Among the passing nodes the one with the smallest position + F_ext distance wins; within one
frame the assignment is one-to-one.
A matched node is updated (sigma + 1, sigma-weighted running means of position and F_ext, the
larger keypoint set kept, the appearance and surround histograms added up, the footprints
joined); otherwise a new node joins the graph, connected to every reachable instance.

Reachability (Eq. 3): ``w_ij = (1 - lambda) * d + lambda * o`` with d the Euclidean distance
(metres) and o the obstacle fraction of the straight line between the two instances on the
occupancy grid (obstacle samples / samples, ignoring ``endpoint_clearance_m`` at both ends,
where the objects themselves are). A pair is reachable when ``d <= max_edge_length_m`` and
``o <= max_obstacle_fraction``.

File format (JSON, UTF-8, not pickle), version 1::

    {"format": "dgn_ros.ikg", "version": 1, "categories": [...F_ext vocabulary...],
     "next_id": int,
     "nodes": [{"id", "category", "position": [x, y, z], "f_ext": ARRAY, "keypoints": ARRAY,
                "descriptors": ARRAY, "sigma", "first_seen", "last_seen", "visited", "score",
                "appearance": ARRAY (optional: colour-histogram pixel counts, summed over the
                views), "surround": ARRAY (optional: the same of the ring around the
                instance), "footprint": ARRAY (optional: (k, 2) floor points of the
                instance, one per 0.1 m cell, see dgn_ros/core/footprint.py),
                "seen_from": [x, y] | null}],
     "edges": [[u, v, weight, distance, obstacle_fraction]]}

with ``ARRAY = {"dtype": "float32", "shape": [...], "data": base64 of little-endian bytes}``.
"""

from __future__ import annotations

import base64
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

import networkx as nx
import numpy as np

from dgn_ros.core.atomic_io import write_json_atomic
from dgn_ros.core.config import IKGConfig
from dgn_ros.core.features import external_features
from dgn_ros.core.footprint import distance_to_footprint, merge_footprints
from dgn_ros.core.matching import KeypointMatcher, MutualNearestNeighbourMatcher, match_degree
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.occupancy import OccupancyGrid

IKG_FORMAT = "dgn_ros.ikg"
IKG_VERSION = 1


class IKGFormatError(ValueError):
    """An IKG file is damaged, from another version, or has a bad field (named in the message)."""


def _footprint_of(ob: InstanceObservation) -> np.ndarray:
    fp = getattr(ob, "footprint", None)
    return np.zeros((0, 2), np.float32) if fp is None else \
        np.asarray(fp, np.float32).reshape(-1, 2).copy()


class ObservationError(ValueError):
    """An observation handed to the IKG is malformed (the message names the field)."""


def _encode(arr: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(arr, dtype="<f4")
    return {"dtype": "float32", "shape": list(a.shape),
            "data": base64.b64encode(a.tobytes()).decode("ascii")}


def _decode(obj: Any, where: str) -> np.ndarray:
    if not isinstance(obj, dict) or obj.get("dtype") != "float32":
        raise IKGFormatError(f"{where}: expected a float32 array object")
    shape = obj.get("shape")
    if not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape):
        raise IKGFormatError(f"{where}: bad array shape {shape!r}")
    try:
        raw = base64.b64decode(obj.get("data", ""), validate=True)
    except (ValueError, TypeError) as exc:
        raise IKGFormatError(f"{where}: array data is not base64 ({exc})") from exc
    n = int(np.prod(shape)) if shape else 1
    if len(raw) != 4 * n:
        raise IKGFormatError(f"{where}: array data has {len(raw)} bytes, shape needs {4 * n}")
    return np.frombuffer(raw, dtype="<f4").astype(np.float32).reshape(shape)


class InternalKnowledgeGraph:
    """Instances + reachability, backed by a ``networkx.Graph`` (``self.graph``)."""

    def __init__(self, categories: Sequence[str], cfg: IKGConfig | None = None,
                 matcher: KeypointMatcher | None = None):
        self.categories: list[str] = list(categories)
        self.cat_index: dict[str, int] = {c: i for i, c in enumerate(self.categories)}
        self.cfg = cfg or IKGConfig()
        self.matcher: KeypointMatcher = matcher or MutualNearestNeighbourMatcher()
        self.graph = nx.Graph()
        self.next_id = 0
        # dense mirrors of node positions for vectorised gating (row = slot)
        self._slot: dict[int, int] = {}
        self._ids: list[int] = []
        self._xy = np.zeros((64, 2), dtype=np.float64)
        self._by_cat: dict[str, list[int]] = {}
        self._occ_cache: tuple[int, int, np.ndarray] | None = None

    # ---- queries ------------------------------------------------------------------------------

    def __len__(self) -> int:
        return self.graph.number_of_nodes()

    def node(self, node_id: int) -> dict[str, Any]:
        return self.graph.nodes[node_id]

    def distance_to_instance(self, node_id: int, xy: Sequence[float]) -> float:
        """How far (metres, on the floor) ``xy`` is from the instance of ``node_id``: from the
        nearest point of its footprint when it has one (at least as far as from the object:
        the points lie on it), else from its centre. See :mod:`dgn_ros.core.footprint`."""
        data = self.graph.nodes[node_id]
        fp = data.get("footprint")
        if fp is not None and len(fp):
            return distance_to_footprint(fp, (float(xy[0]), float(xy[1])))
        p = data["position"]
        return math.hypot(float(p[0]) - float(xy[0]), float(p[1]) - float(xy[1]))

    @property
    def node_ids(self) -> list[int]:
        return list(self._ids)

    def positions_xy(self) -> np.ndarray:
        """``(n, 2)`` positions in :attr:`node_ids` order (a copy)."""
        return self._xy[:len(self._ids)].copy()

    def nodes_of(self, category: str) -> list[int]:
        return list(self._by_cat.get(category, ()))

    def mark_visited(self, node_id: int, visited: bool = True) -> None:
        self.graph.nodes[node_id]["visited"] = bool(visited)

    # ---- association --------------------------------------------------------------------------

    def _validate(self, ob: InstanceObservation, k: int) -> None:
        where = f"observation {k} ({getattr(ob, 'category', '?')!r})"
        if not isinstance(ob.category, str) or not ob.category:
            raise ObservationError(f"{where}: field 'category' must be a non-empty string")
        pos = np.asarray(ob.position, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ObservationError(f"{where}: field 'position' must be 3 finite numbers, "
                                   f"got {ob.position!r}")
        kp = np.asarray(ob.keypoints)
        de = np.asarray(ob.descriptors)
        if kp.ndim != 2 or kp.shape[1] != 2:
            raise ObservationError(f"{where}: field 'keypoints' must be (K, 2), got {kp.shape}")
        if de.ndim != 2 or (de.shape[0] != kp.shape[0] and de.size):
            raise ObservationError(f"{where}: field 'descriptors' must be (K, D) with K = "
                                   f"{kp.shape[0]}, got {de.shape}")
        fp = np.asarray(getattr(ob, "footprint", np.zeros((0, 2))))
        if fp.size and (fp.ndim != 2 or fp.shape[1] != 2 or not np.all(np.isfinite(fp))):
            raise ObservationError(f"{where}: field 'footprint' must be (k, 2) finite "
                                   f"numbers, got shape {fp.shape}")

    def _keypoint_ok(self, ob: InstanceObservation, data: dict[str, Any]) -> tuple[bool, float]:
        a, b = np.asarray(ob.descriptors), data["descriptors"]
        if a.size == 0 or b.size == 0 or a.shape[1] != b.shape[1]:
            return True, 0.0  # no F_int on one side: category + F_ext decide
        m = self.matcher.match(a, b)
        deg = match_degree(m, a.shape[0], b.shape[0])
        cfg = self.cfg
        return (len(m) >= cfg.min_keypoint_matches and deg >= cfg.min_match_degree), deg

    def associate(self, ob: InstanceObservation, f_ext: np.ndarray,
                  exclude: set[int] | None = None) -> list[tuple[float, int]]:
        """Nodes that may be the same instance as ``ob``: ``[(cost, node_id)]``, best first."""
        ids = self._by_cat.get(ob.category)
        if not ids:
            return []
        slots = np.fromiter((self._slot[i] for i in ids), dtype=np.int64, count=len(ids))
        d = np.linalg.norm(self._xy[slots] - np.asarray(ob.position, np.float64)[:2], axis=1)
        out = []
        for j in np.flatnonzero(d <= self.cfg.position_gate_m):
            nid = ids[int(j)]
            if exclude and nid in exclude:
                continue
            data = self.graph.nodes[nid]
            fd = float(np.linalg.norm(data["f_ext"].astype(np.float64) - f_ext))
            if fd > self.cfg.fext_max_distance:
                continue
            ok = d[j] <= self.cfg.merge_radius_m or self._keypoint_ok(ob, data)[0]
            if ok:
                out.append((float(d[j]) + fd, nid))
        out.sort()
        return out

    def add_observations(self, obs: Sequence[InstanceObservation],
                         grid: OccupancyGrid | None = None,
                         robot_xy: Sequence[float] | None = None,
                         stamp: float | None = None) -> list[int]:
        """Fuse one frame's observations; returns the node id of each observation, in order."""
        obs = list(obs)
        for k, ob in enumerate(obs):
            self._validate(ob, k)
        if not obs:
            return []
        pos = np.stack([np.asarray(o.position, dtype=np.float64) for o in obs])
        cats = [self.cat_index.get(o.category, -1) for o in obs]
        fext = external_features(pos, cats, len(self.categories), self.cfg.robot_size_m)
        pairs: list[tuple[float, int, int]] = []
        for k, ob in enumerate(obs):
            for cost, nid in self.associate(ob, fext[k].astype(np.float64)):
                pairs.append((cost, k, nid))
        pairs.sort()
        assigned: dict[int, int] = {}
        taken: set[int] = set()
        for _, k, nid in pairs:
            if k in assigned or nid in taken:
                continue
            assigned[k] = nid
            taken.add(nid)
        seen_from = None if robot_xy is None else (float(robot_xy[0]), float(robot_xy[1]))
        result = []
        for k, ob in enumerate(obs):
            t = float(ob.stamp if stamp is None else stamp)
            if k in assigned:
                nid = assigned[k]
                moved = self._update_node(nid, ob, fext[k], t, seen_from)
                if moved > self.cfg.edge_update_min_shift_m:
                    self._connect(nid, grid)
            else:
                nid = self._add_node(ob, fext[k], t, seen_from)
                self._connect(nid, grid)
            result.append(nid)
        return result

    def _trim(self, ob: InstanceObservation) -> tuple[np.ndarray, np.ndarray]:
        kmax = self.cfg.max_keypoints_per_node
        kp = np.asarray(ob.keypoints, dtype=np.float32)[:kmax].copy()
        de = np.asarray(ob.descriptors, dtype=np.float32)
        if de.size == 0:
            de = np.zeros((0, de.shape[1] if de.ndim == 2 else 0), np.float32)
        else:
            de = de[:kmax].copy()
        return kp, de

    def _add_node(self, ob: InstanceObservation, f_ext: np.ndarray, stamp: float,
                  seen_from: tuple[float, float] | None, node_id: int | None = None) -> int:
        nid = self.next_id if node_id is None else int(node_id)
        self.next_id = max(self.next_id, nid + 1)
        kp, de = self._trim(ob)
        self.graph.add_node(nid, category=ob.category,
                            position=np.asarray(ob.position, dtype=np.float64).copy(),
                            f_ext=np.asarray(f_ext, dtype=np.float32).copy(), keypoints=kp,
                            descriptors=de, sigma=1, first_seen=stamp, last_seen=stamp,
                            visited=False, score=float(ob.score), seen_from=seen_from,
                            appearance=np.asarray(ob.appearance, np.float32).reshape(-1).copy(),
                            surround=np.asarray(ob.surround, np.float32).reshape(-1).copy(),
                            footprint=_footprint_of(ob))
        self._index_node(nid)
        return nid

    def _index_node(self, nid: int) -> None:
        data = self.graph.nodes[nid]
        slot = len(self._ids)
        if slot >= len(self._xy):
            self._xy = np.concatenate([self._xy, np.zeros_like(self._xy)])
        self._xy[slot] = data["position"][:2]
        self._slot[nid] = slot
        self._ids.append(nid)
        self._by_cat.setdefault(data["category"], []).append(nid)

    def _update_node(self, nid: int, ob: InstanceObservation, f_ext: np.ndarray, stamp: float,
                     seen_from: tuple[float, float] | None) -> float:
        data = self.graph.nodes[nid]
        s = data["sigma"]
        old = data["position"]
        new = (old * s + np.asarray(ob.position, np.float64)) / (s + 1)
        data["position"] = new
        data["f_ext"] = ((data["f_ext"].astype(np.float64) * s + f_ext) / (s + 1)).astype(
            np.float32)
        data["sigma"] = s + 1
        data["last_seen"] = max(data["last_seen"], stamp)
        data["score"] = max(data["score"], float(ob.score))
        if seen_from is not None:
            data["seen_from"] = seen_from
        if np.asarray(ob.keypoints).shape[0] > data["keypoints"].shape[0]:
            data["keypoints"], data["descriptors"] = self._trim(ob)
        for key in ("appearance", "surround"):
            add = np.asarray(getattr(ob, key), np.float32).reshape(-1)
            if add.size:  # pixel counts add up: the pixel-weighted mean over the views
                have = data[key]
                data[key] = have + add if have.size == add.size else add.copy()
        data["footprint"] = merge_footprints(data["footprint"], _footprint_of(ob))
        self._xy[self._slot[nid]] = new[:2]
        return float(np.linalg.norm(new[:2] - old[:2]))

    # ---- reachability (Eq. 3) ----------------------------------------------------------------

    def _occupied(self, grid: OccupancyGrid) -> np.ndarray:
        key = (id(grid), grid.version)
        if self._occ_cache is None or self._occ_cache[:2] != key:
            self._occ_cache = (key[0], key[1], grid.occupied())
        return self._occ_cache[2]

    def obstacle_fraction(self, a_xy: np.ndarray, b_xy: np.ndarray,
                          grid: OccupancyGrid | None) -> np.ndarray:
        """o(v_i, v_j) of Eq. 3 from point a to each of the points ``b_xy`` (n, 2)."""
        b_xy = np.asarray(b_xy, dtype=np.float64).reshape(-1, 2)
        if grid is None or len(b_xy) == 0:
            return np.zeros(len(b_xy))
        a = np.asarray(a_xy, dtype=np.float64)[:2]
        occ = self._occupied(grid)
        delta = b_xy - a
        length = np.linalg.norm(delta, axis=1)
        res = grid.resolution
        n = max(2, int(math.ceil(length.max() / res)) + 1)  # about one sample per cell
        t = np.linspace(0.0, 1.0, n)
        along = length[:, None] * t[None, :]
        clear = self.cfg.endpoint_clearance_m
        use = (along >= clear) & (along <= length[:, None] - clear)
        cols = np.floor((a[0] + delta[:, 0:1] * t - grid.origin[0]) / res).astype(np.int64)
        rows = np.floor((a[1] + delta[:, 1:2] * t - grid.origin[1]) / res).astype(np.int64)
        inside = (rows >= 0) & (rows < occ.shape[0]) & (cols >= 0) & (cols < occ.shape[1])
        hit = occ[np.clip(rows, 0, occ.shape[0] - 1), np.clip(cols, 0, occ.shape[1] - 1)]
        hit &= inside & use
        count = use.sum(axis=1)
        return np.where(count > 0, hit.sum(axis=1) / np.maximum(count, 1), 0.0)

    def reachability_weight(self, distance: float | np.ndarray,
                            obstacle_fraction: float | np.ndarray) -> float | np.ndarray:
        """Eq. 3: ``w_ij = (1 - lambda) * d(v_i, v_j) + lambda * o(v_i, v_j)``."""
        lam = self.cfg.reachability_lambda
        return (1.0 - lam) * distance + lam * obstacle_fraction

    def _connect(self, nid: int, grid: OccupancyGrid | None) -> None:
        """(Re)compute the reachability edges of one node to all others."""
        self.graph.remove_edges_from(list(self.graph.edges(nid)))
        n = len(self._ids)
        if n < 2:
            return
        me = self._xy[self._slot[nid]]
        xy = self._xy[:n]
        d = np.linalg.norm(xy - me, axis=1)
        cand = np.flatnonzero(d <= self.cfg.max_edge_length_m)
        cand = cand[cand != self._slot[nid]]
        if len(cand) == 0:
            return
        o = self.obstacle_fraction(me, xy[cand], grid)
        ok = o <= self.cfg.max_obstacle_fraction
        w = self.reachability_weight(d[cand], o)
        self.graph.add_edges_from(
            (nid, self._ids[int(i)], {"weight": float(wi), "distance": float(di),
                                       "obstacle_fraction": float(oi)})
            for i, wi, di, oi, k in zip(cand, w, d[cand], o, ok) if k)

    def refresh_edges(self, grid: OccupancyGrid | None) -> None:
        """Recompute every edge (after the map changed a lot, e.g. at the end of an episode)."""
        for nid in list(self._ids):
            self._connect(nid, grid)

    # ---- files ------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        nodes = []
        for nid in self._ids:
            d = self.graph.nodes[nid]
            nodes.append({"id": nid, "category": d["category"],
                          "position": [float(v) for v in d["position"]],
                          "f_ext": _encode(d["f_ext"]), "keypoints": _encode(d["keypoints"]),
                          "descriptors": _encode(d["descriptors"]), "sigma": int(d["sigma"]),
                          "first_seen": float(d["first_seen"]),
                          "last_seen": float(d["last_seen"]), "visited": bool(d["visited"]),
                          "score": float(d["score"]),
                          "appearance": _encode(d["appearance"]),
                          "surround": _encode(d["surround"]),
                          "footprint": _encode(d["footprint"]),
                          "seen_from": None if d["seen_from"] is None
                          else [float(v) for v in d["seen_from"]]})
        edges = [[int(u), int(v), float(e["weight"]), float(e["distance"]),
                  float(e["obstacle_fraction"])] for u, v, e in self.graph.edges(data=True)]
        return {"format": IKG_FORMAT, "version": IKG_VERSION, "categories": self.categories,
                "next_id": self.next_id, "nodes": nodes, "edges": edges}

    def save(self, path: str | os.PathLike) -> Path:
        """Write the graph atomically (temp file + fsync + rename)."""
        write_json_atomic(path, self.to_dict())
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike, cfg: IKGConfig | None = None,
             matcher: KeypointMatcher | None = None) -> "InternalKnowledgeGraph":
        where = str(path)
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise IKGFormatError(f"{where}: IKG file not found") from exc
        except (OSError, UnicodeDecodeError) as exc:
            raise IKGFormatError(f"{where}: cannot read IKG file ({exc})") from exc
        except json.JSONDecodeError as exc:
            raise IKGFormatError(f"{where}: not valid JSON (damaged file?): {exc}") from exc
        return cls.from_dict(data, cfg, matcher, where=where)

    @classmethod
    def from_dict(cls, data: Any, cfg: IKGConfig | None = None,
                  matcher: KeypointMatcher | None = None,
                  where: str = "<dict>") -> "InternalKnowledgeGraph":
        if not isinstance(data, dict):
            raise IKGFormatError(f"{where}: top level must be an object")
        if data.get("format") != IKG_FORMAT:
            raise IKGFormatError(f"{where}: field 'format' must be {IKG_FORMAT!r}, "
                                 f"got {data.get('format')!r}")
        if data.get("version") != IKG_VERSION:
            raise IKGFormatError(f"{where}: field 'version' is {data.get('version')!r}; this "
                                 f"code reads version {IKG_VERSION} only")
        for key, typ in (("categories", list), ("next_id", int), ("nodes", list),
                         ("edges", list)):
            if not isinstance(data.get(key), typ):
                raise IKGFormatError(f"{where}: field {key!r} missing or not a {typ.__name__}")
        ikg = cls(data["categories"], cfg, matcher)
        n_cat = len(ikg.categories)
        for k, nd in enumerate(data["nodes"]):
            w = f"{where}: nodes[{k}]"
            try:
                nid = int(nd["id"])
                if nid in ikg.graph:
                    raise IKGFormatError(f"{w}: duplicate id {nid}")
                pos = np.array(nd["position"], dtype=np.float64)
                if pos.shape != (3,) or not np.all(np.isfinite(pos)):
                    raise IKGFormatError(f"{w}: field 'position' must be 3 finite numbers")
                f_ext = _decode(nd["f_ext"], f"{w}.f_ext")
                if f_ext.shape != (n_cat,):
                    raise IKGFormatError(f"{w}: field 'f_ext' has shape {f_ext.shape}, "
                                         f"expected ({n_cat},)")
                kp = _decode(nd["keypoints"], f"{w}.keypoints")
                de = _decode(nd["descriptors"], f"{w}.descriptors")
                if kp.ndim != 2 or de.ndim != 2:
                    raise IKGFormatError(f"{w}: keypoints/descriptors must be 2-D")
                sf = nd["seen_from"]
                app, sur = ((_decode(nd[k], f"{w}.{k}").reshape(-1) if k in nd
                             else np.zeros(0, np.float32))  # older files
                            for k in ("appearance", "surround"))
                fp = (_decode(nd["footprint"], f"{w}.footprint") if "footprint" in nd
                      else np.zeros((0, 2), np.float32))  # older files
                if fp.size and (fp.ndim != 2 or fp.shape[1] != 2 or
                                not np.all(np.isfinite(fp))):
                    raise IKGFormatError(f"{w}: field 'footprint' must be (k, 2) finite "
                                         f"numbers, got shape {fp.shape}")
                ikg.graph.add_node(nid, category=str(nd["category"]), position=pos,
                                   f_ext=f_ext, keypoints=kp, descriptors=de,
                                   sigma=int(nd["sigma"]), first_seen=float(nd["first_seen"]),
                                   last_seen=float(nd["last_seen"]),
                                   visited=bool(nd["visited"]), score=float(nd["score"]),
                                   seen_from=None if sf is None else (float(sf[0]),
                                                                      float(sf[1])),
                                   appearance=app.astype(np.float32),
                                   surround=sur.astype(np.float32),
                                   footprint=fp.reshape(-1, 2).astype(np.float32))
            except IKGFormatError:
                raise
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                raise IKGFormatError(f"{w}: missing or bad field ({exc!r})") from exc
            ikg._index_node(nid)
        ikg.next_id = max(int(data["next_id"]), max(ikg._ids, default=-1) + 1)
        for k, e in enumerate(data["edges"]):
            try:
                u, v, wgt, dist, obs = int(e[0]), int(e[1]), float(e[2]), float(e[3]), float(e[4])
            except (TypeError, ValueError, IndexError) as exc:
                raise IKGFormatError(f"{where}: edges[{k}] must be [u, v, weight, distance, "
                                     f"obstacle_fraction]") from exc
            if u not in ikg.graph or v not in ikg.graph:
                raise IKGFormatError(f"{where}: edges[{k}] names a node that does not exist")
            ikg.graph.add_edge(u, v, weight=wgt, distance=dist, obstacle_fraction=obs)
        return ikg
