"""Self-collision pairs to leave unchecked, for a robot whose SRDF lists none: computed as MoveIt's
setup assistant does, and cached under the description's hash.

A pair of links is disabled when it is
- adjacent: a link and its nearest ancestor with collision geometry (links without geometry are
  passed through, as the setup assistant's connection graph does);
- in collision at the default (start) configuration;
- always in collision: in at least `ALWAYS_FRACTION` of the sampled configurations;
- never in collision over `SAMPLES` configurations drawn uniformly within the joint limits.
Every other pair is checked. The answer is an SRDF of `<disable_collisions>` elements, the form
Pinocchio's `removeCollisionPairsFromXML` reads.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

# The setup assistant's default sampling density is 10 000. For the xArm7 with our hand (54 link
# pairs) 2 000 samples took 0.4 s, 10 000 3.0 s, and both disabled the same 29 pairs, among them
# exactly the never-colliding pairs of the xArm7's own SRDF (2026-12-24).
SAMPLES = 2000
ALWAYS_FRACTION = 0.95
SEED = 0
CACHE_VERSION = 1


def cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "demo_planner_ros" / "self_collision"


def _link_pairs(model: pin.Model, geom: pin.GeometryModel) -> list[tuple[str, str]]:
    return [(model.frames[geom.geometryObjects[p.first].parentFrame].name,
             model.frames[geom.geometryObjects[p.second].parentFrame].name) for p in geom.collisionPairs]


def adjacent_pairs(urdf_root: ET.Element) -> set[frozenset[str]]:
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in urdf_root.findall("joint")
                 if j.find("child") is not None and j.find("parent") is not None}
    with_geometry = {el.get("name") for el in urdf_root.findall("link") if el.find("collision") is not None}
    out = set()
    for link in with_geometry:
        parent = parent_of.get(link)
        while parent is not None and parent not in with_geometry:
            parent = parent_of.get(parent)
        if parent is not None:
            out.add(frozenset((link, parent)))
    return out


def compute_disabled_pairs(model: pin.Model, geom: pin.GeometryModel, urdf_root: ET.Element, default_q: np.ndarray,
                           samples: int = SAMPLES, seed: int = SEED) -> list[tuple[str, str, str]]:
    """(link1, link2, reason) of every pair to disable; `geom` has all its pairs added."""
    reasons: dict[frozenset[str], str] = {p: "Adjacent" for p in adjacent_pairs(urdf_root)}
    pairs = _link_pairs(model, geom)
    data, gdata = model.createData(), pin.GeometryData(geom)

    def colliding(q: np.ndarray) -> np.ndarray:
        pin.computeCollisions(model, data, geom, gdata, q, False)
        return np.array([r.isCollision() for r in gdata.collisionResults], dtype=bool)

    hits = np.zeros(len(pairs), dtype=int)
    rng = np.random.default_rng(seed)
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for _ in range(samples):
        hits += colliding(rng.uniform(lower, upper))
    at_default = colliding(np.asarray(default_q, dtype=float))
    # Link pairs made of several geometry pairs: a link pair collides when any of its geometry pairs does.
    by_link: dict[frozenset[str], list[int]] = {}
    for k, (a, b) in enumerate(pairs):
        if a != b:
            by_link.setdefault(frozenset((a, b)), []).append(k)
    for link_pair, ks in by_link.items():
        if link_pair in reasons:
            continue
        if at_default[ks].any():
            reasons[link_pair] = "Default"
        elif hits[ks].max() >= ALWAYS_FRACTION * samples:
            reasons[link_pair] = "Always"
        elif hits[ks].sum() == 0:
            reasons[link_pair] = "Never"
    return sorted((*sorted(p), r) for p, r in reasons.items())


def srdf_of_pairs(name: str, pairs: list[tuple[str, str, str]]) -> str:
    root = ET.Element("robot", name=name)
    for a, b, reason in pairs:
        ET.SubElement(root, "disable_collisions", link1=a, link2=b, reason=reason)
    return ET.tostring(root, encoding="unicode")


def disabled_pairs_srdf(name: str, digest: str, model: pin.Model, geom: pin.GeometryModel,
                        urdf_root: ET.Element, default_q: np.ndarray) -> str:
    """The SRDF of the computed pairs, from the cache when this description was seen before."""
    path = cache_dir() / f"{digest}-v{CACHE_VERSION}-{SAMPLES}.json"
    try:
        pairs = [tuple(p) for p in json.loads(path.read_text())["pairs"]]
    except (OSError, ValueError, KeyError, TypeError):
        pairs = compute_disabled_pairs(model, geom, urdf_root, default_q)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".tmp{os.getpid()}")
            tmp.write_text(json.dumps({"robot": name, "samples": SAMPLES, "pairs": pairs}, indent=1))
            tmp.replace(path)
        except OSError:
            pass        # a read-only home: computed again next time
    return srdf_of_pairs(name, pairs)
