"""Two looks at the same, unmoved rack: the later view's targets, with the obstacles both views saw.

A re-look after a view that left no plan sees the same tubes from elsewhere: what one view leaves uncertain (a
silhouette whose end it does not see) the other often measures. The targets stay the later view's own (they are in
its frame, and the pick's PNG draws them there); the obstacles take, per tube, the detection with the smaller
height uncertainty, and keep the tubes only the earlier view saw.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from grasp.pick.mapping import DetectedTube
from grasp.pick.perception import Perception

SAME_TUBE_M = 0.008  # two tops closer than this horizontally are one tube (rack holes are 20 mm apart)


def height_sigma_m(tube: DetectedTube) -> float:
    """The 1-sigma (m) of the tube's top height: its silhouette's, or the mapped covariance's vertical one."""
    return tube.top.height_sigma_m if tube.top.height_sigma_m is not None else float(tube.sigma_base_m[2])


def merge_views(earlier: Perception, later: Perception) -> Perception:
    """The later perception, its uncertain tubes replaced by the earlier view's detection of the same tube when
    that one's height is less uncertain, plus, as obstacles, the earlier view's tubes the later one did not see
    (renumbered after the later view's indices so that every scene name stays unique). Only valid when nothing
    moved between the two captures."""
    earlier_tubes = earlier.obstacles
    earlier_xy = np.array([t.top_base_m[:2] for t in earlier_tubes]).reshape(-1, 2)
    matched: set[int] = set()

    def same(tube: DetectedTube) -> int | None:
        if len(earlier_tubes) == 0:
            return None
        distances = np.linalg.norm(earlier_xy - tube.top_base_m[:2], axis=1)
        nearest = int(np.argmin(distances))
        return nearest if distances[nearest] < SAME_TUBE_M else None

    for tube in later.tubes:
        match = same(tube)
        if match is not None:
            matched.add(match)
    uncertain = []
    next_index = 1 + max((t.index for t in later.obstacles), default=-1)
    for tube in later.uncertain:
        match = same(tube)
        if match is not None:
            matched.add(match)
            if height_sigma_m(earlier_tubes[match]) < height_sigma_m(tube):
                tube = replace(earlier_tubes[match], index=tube.index)
        uncertain.append(tube)
    for position, tube in enumerate(earlier_tubes):
        if position not in matched:
            uncertain.append(replace(tube, index=next_index))
            next_index += 1
    return replace(later, uncertain=uncertain)
