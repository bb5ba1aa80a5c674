"""The bridge from detector labels (COCO-80) to the EKG vocabulary (AI2-THOR object types).

The EKG is built from iTHOR layouts, so it speaks AI2-THOR ``objectType`` names ("Sofa",
"Television"). A COCO detector says "couch" and "tv". Every place where a detector label meets
the EKG goes through :func:`coco_to_thor`, so that the mapping is decided once.

Only COCO classes with a household counterpart among the 118 iTHOR object types are mapped.
Left out on purpose (no AI2-THOR type): person, animals, vehicles, street furniture, bags,
ties, skis and other outdoor sports gear, most foods (banana, orange, broccoli, carrot, hot dog,
pizza, donut, cake, sandwich), mouse, keyboard, scissors, hair drier, toothbrush, bench.
Closest-type choices are marked below.
"""

from __future__ import annotations

#: COCO-80 class name (as in the COCO annotation files) -> AI2-THOR object type.
COCO_TO_THOR: dict[str, str] = {
    "sports ball": "BasketBall",        # the only ball type in iTHOR
    "baseball bat": "BaseballBat",
    "tennis racket": "TennisRacket",
    "bottle": "Bottle",
    "wine glass": "Cup",                # iTHOR has no wine glass
    "cup": "Cup",
    "fork": "Fork",
    "knife": "Knife",
    "spoon": "Spoon",
    "bowl": "Bowl",
    "apple": "Apple",
    "chair": "Chair",
    "couch": "Sofa",
    "potted plant": "HousePlant",
    "bed": "Bed",
    "dining table": "DiningTable",
    "toilet": "Toilet",
    "tv": "Television",
    "laptop": "Laptop",
    "remote": "RemoteControl",
    "cell phone": "CellPhone",
    "microwave": "Microwave",
    "oven": "StoveBurner",              # iTHOR models the stove by its burners
    "toaster": "Toaster",
    "sink": "Sink",
    "refrigerator": "Fridge",
    "book": "Book",
    "clock": "AlarmClock",              # the only clock type in iTHOR
    "vase": "Vase",
    "teddy bear": "TeddyBear",
}

#: Spellings used by other label files (Darknet/VOC ``coco.names``, Ultralytics) -> COCO name.
LABEL_ALIASES: dict[str, str] = {
    "sofa": "couch",
    "pottedplant": "potted plant",
    "diningtable": "dining table",
    "tvmonitor": "tv",
    "tv monitor": "tv",
    "cellphone": "cell phone",
    "mobile phone": "cell phone",
    "sportsball": "sports ball",
    "wineglass": "wine glass",
    "teddybear": "teddy bear",
    "fridge": "refrigerator",
}

_THOR_BY_LOWER = {v.lower(): v for v in COCO_TO_THOR.values()}


def normalise_label(label: str) -> str:
    """Lower case, ``_``/``-`` as spaces, single spaces, aliases resolved."""
    text = " ".join(label.replace("_", " ").replace("-", " ").lower().split())
    return LABEL_ALIASES.get(text, text)


def coco_to_thor(label: str, thor_types: set[str] | frozenset[str] | None = None) -> str | None:
    """The AI2-THOR type for a detector label, or ``None`` when it has no household counterpart.

    A label that already is an AI2-THOR type (ground-truth semantics from the simulator) is
    returned unchanged when it is in ``thor_types`` (e.g. ``ekg.categories``) or in the mapping's
    values.
    """
    if not isinstance(label, str):
        raise TypeError(f"detector label must be a string, got {type(label).__name__}")
    if thor_types is not None and label in thor_types:
        return label
    mapped = COCO_TO_THOR.get(normalise_label(label))
    if mapped is not None:
        return mapped
    return _THOR_BY_LOWER.get(label.lower()) if label else None
