"""``dgn-build-ekg``: the EKG prior from the object layouts of the 120 iTHOR rooms (Sec. III-A.3).

Relations. Two objects of one room are related when the gap between their axis-aligned
bounding boxes is at most ``r = ekg.neighbour_radius_m``; the relation weighs ``1 - gap / r``
(1 for touching boxes, 0 at the radius), plus ``ekg.receptacle_weight`` when one object lies in
the other (``parentReceptacles``, e.g. a book on a shelf). Box gaps rather than centre distances
are used so that large furniture (counter tops, beds) relates to what stands on or beside it.
psi(a, b) sums the weights of all related pairs of categories a and b over the 120 rooms; the
conditional matrix follows with Eq. 4 (see :mod:`dgn_ros.core.ekg` for the reading chosen).

The source is ``ai2thor-object-metadata.json`` from the ``procthor`` wheel (cached by
:mod:`dgn_ros.procthor_data`); the written file records its sha256 and all parameters.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from dgn_ros.core.config import ConfigError, EKGConfig, load_config
from dgn_ros.core.ekg import (EKGFormatError, ExternalKnowledgeGraph, normalise_columns_to_rows)
from dgn_ros.core.room_types import RoomTypePrior, room_type_counts

ROOM_KEYS = ("kitchens", "living_rooms", "bedrooms", "bathrooms")
#: FloorPlan number of list index 0 for each room key (index i is FloorPlan{base + i + 1}).
ROOM_BASES = {"kitchens": 0, "living_rooms": 200, "bedrooms": 300, "bathrooms": 400}
#: each room key's room type, named as ProcTHOR's houses name their rooms' ``roomType``
ROOM_TYPES = {"kitchens": "Kitchen", "living_rooms": "LivingRoom", "bedrooms": "Bedroom",
              "bathrooms": "Bathroom"}


class MetadataError(ValueError):
    """The object metadata does not have the expected structure."""


def _box(obj: dict[str, Any], where: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        aabb = obj["axisAlignedBoundingBox"]
        c, s = aabb["center"], aabb["size"]
        return (np.array([c["x"], c["y"], c["z"]], dtype=np.float64),
                np.array([s["x"], s["y"], s["z"]], dtype=np.float64))
    except (KeyError, TypeError) as exc:
        raise MetadataError(f"{where}: object {obj.get('objectId', '?')!r} has no usable "
                            f"axisAlignedBoundingBox ({exc!r})") from exc


def relation_weights(rooms: Sequence[Sequence[dict[str, Any]]], cfg: EKGConfig,
                     categories: list[str] | None = None,
                     where: str = "metadata") -> tuple[list[str], np.ndarray, dict[str, int]]:
    """psi: symmetric relation weights between categories, summed over rooms.

    Returns ``(categories, psi, object_counts)``; categories are sorted unless given.
    """
    exclude = set(cfg.exclude_types)
    cleaned: list[list[dict[str, Any]]] = []
    counts: dict[str, int] = {}
    for r, room in enumerate(rooms):
        if not isinstance(room, list):
            raise MetadataError(f"{where}: room {r} is not a list of objects")
        objs = []
        for obj in room:
            if not isinstance(obj, dict) or not isinstance(obj.get("objectType"), str):
                raise MetadataError(f"{where}: room {r} has an object without objectType")
            if obj["objectType"] in exclude:
                continue
            objs.append(obj)
            counts[obj["objectType"]] = counts.get(obj["objectType"], 0) + 1
        cleaned.append(objs)
    cats = sorted(counts) if categories is None else list(categories)
    index = {c: i for i, c in enumerate(cats)}
    psi = np.zeros((len(cats), len(cats)), dtype=np.float64)
    radius = cfg.neighbour_radius_m
    for r, objs in enumerate(cleaned):
        objs = [o for o in objs if o["objectType"] in index]
        if len(objs) < 2:
            continue
        boxes = [_box(o, f"{where}: room {r}") for o in objs]
        centre = np.stack([b[0] for b in boxes])
        half = np.stack([b[1] for b in boxes]) / 2.0
        gap_axes = np.abs(centre[:, None, :] - centre[None, :, :]) - (half[:, None] + half[None])
        gap = np.linalg.norm(np.clip(gap_axes, 0.0, None), axis=2)
        weight = np.clip(1.0 - gap / radius, 0.0, None)
        ids = [o.get("objectId") for o in objs]
        pos = {oid: k for k, oid in enumerate(ids) if oid is not None}
        for a, o in enumerate(objs):
            for parent in o.get("parentReceptacles") or ():
                b = pos.get(parent)
                if b is not None and b != a:
                    weight[a, b] += cfg.receptacle_weight
                    weight[b, a] += cfg.receptacle_weight
        np.fill_diagonal(weight, 0.0)
        cat_idx = np.array([index[o["objectType"]] for o in objs])
        iu, ju = np.triu_indices(len(objs), k=1)
        w = weight[iu, ju]
        keep = w > 0
        ci, cj, w = cat_idx[iu[keep]], cat_idx[ju[keep]], w[keep]
        if not cfg.include_self_pairs:
            other = ci != cj
            ci, cj, w = ci[other], cj[other], w[other]
        np.add.at(psi, (ci, cj), w)
        off = ci != cj
        np.add.at(psi, (cj[off], ci[off]), w[off])
    return cats, psi, counts


def build_ekg(metadata: dict[str, Any] | bytes | None = None, cfg: EKGConfig | None = None,
              source: dict[str, Any] | None = None) -> ExternalKnowledgeGraph:
    """The EKG from iTHOR object metadata (the procthor wheel's file when ``metadata`` is None)."""
    cfg = cfg or EKGConfig()
    src: dict[str, Any] = dict(source or {})
    if metadata is None:
        from dgn_ros.procthor_data import (ITHOR_OBJECT_METADATA, PROCTHOR_VERSION,
                                           read_member)
        import hashlib
        raw = read_member(ITHOR_OBJECT_METADATA)
        src.update({"package": f"procthor=={PROCTHOR_VERSION}", "member": ITHOR_OBJECT_METADATA,
                    "sha256": hashlib.sha256(raw).hexdigest()})
        metadata = raw
    if isinstance(metadata, (bytes, bytearray)):
        try:
            metadata = json.loads(metadata)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise MetadataError(f"object metadata is not valid JSON: {exc}") from exc
    if not isinstance(metadata, dict):
        raise MetadataError("object metadata must be a JSON object with room lists")
    rooms: list[list[dict[str, Any]]] = []
    scenes: list[str] = []
    types: list[str] = []
    for key in ROOM_KEYS:
        if key not in metadata:
            raise MetadataError(f"object metadata has no key {key!r}")
        for i, room in enumerate(metadata[key]):
            rooms.append(room)
            scenes.append(f"FloorPlan{ROOM_BASES[key] + i + 1}")
            types.append(ROOM_TYPES[key])
    cats, psi, counts = relation_weights(rooms, cfg)
    type_names = tuple(ROOM_TYPES[k] for k in ROOM_KEYS)
    per_type = room_type_counts(rooms, types, type_names, cfg.exclude_types)
    matrix = normalise_columns_to_rows(psi, cfg.smoothing)
    src.update({"rooms": len(rooms), "room_keys": list(ROOM_KEYS),
                "scenes": f"{scenes[0]}..{scenes[-1]}" if scenes else "",
                "objects": int(sum(counts.values())), "object_counts": dict(sorted(counts.items()))})
    params = {"neighbour_radius_m": cfg.neighbour_radius_m,
              "receptacle_weight": cfg.receptacle_weight, "smoothing": cfg.smoothing,
              "exclude_types": list(cfg.exclude_types),
              "include_self_pairs": cfg.include_self_pairs,
              "relation": "linear kernel 1 - gap/r on AABB gaps + receptacle bonus",
              "normalisation": "P(c_i|c_j) = (psi_ij + a) / sum_k (psi_kj + a); "
                               "matrix[j][i] = P(c_i|c_j)"}
    room_types = RoomTypePrior(type_names, {c: per_type[c] for c in cats if c in per_type})
    return ExternalKnowledgeGraph(cats, matrix, src, params, room_types=room_types)


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point ``dgn-build-ekg``."""
    parser = argparse.ArgumentParser(prog="dgn-build-ekg", description=__doc__.splitlines()[0])
    parser.add_argument("--config", help="DGN config YAML (default config/dgn.yaml)")
    parser.add_argument("--output", help="EKG file to write (default: ekg.path of the config)")
    parser.add_argument("--metadata", help="ai2thor-object-metadata.json to read instead of the "
                                           "procthor wheel's copy")
    parser.add_argument("--show", metavar="CATEGORY", action="append", default=[],
                        help="print the top correlations of a category after building")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(args.config)
        meta = None
        source = {}
        if args.metadata:
            path = Path(args.metadata)
            try:
                meta = path.read_bytes()
            except OSError as exc:
                raise MetadataError(f"{path}: cannot read ({exc.strerror})") from exc
            import hashlib
            source = {"file": path.name, "sha256": hashlib.sha256(meta).hexdigest()}
        ekg = build_ekg(meta, cfg.ekg, source)
        out = Path(args.output) if args.output else cfg.ekg_path()
        ekg.save(out)
        ExternalKnowledgeGraph.load(out)  # read back: the file we ship must validate
    except (ConfigError, MetadataError, EKGFormatError) as exc:
        print(f"dgn-build-ekg: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}: {len(ekg)} categories from {ekg.source['rooms']} rooms, "
          f"{ekg.source['objects']} objects")
    for cat in args.show:
        top = ", ".join(f"{c} {p:.3f}" for c, p in ekg.top(cat, 8))
        print(f"P(. | {cat}): {top}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
