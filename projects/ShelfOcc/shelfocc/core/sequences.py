"""Scene sequences: frames grouped by scene, each scene in time order (the one rule every reader uses).

The label engine (:func:`shelfocc.fileio.infos.group_scenes`), the image enumeration of the
foundation-model caches, the mm dataset's ``frame_idx``/``prev``/``next`` and the RayIoU origins all
order frames with :func:`group_by_scene`, so they agree on which frame is the ``k``-th of its scene.
"""
from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterable
from operator import itemgetter
from typing import Any

_SCENE = itemgetter('scene_name')
_TIME = itemgetter('timestamp')


def group_by_scene(items: Iterable[Any], scene: Callable[[Any], Hashable] = _SCENE,
                   time: Callable[[Any], Any] | None = _TIME) -> OrderedDict[Hashable, list]:
    """Items grouped by scene, scenes in first-seen order, each scene sorted by time.

    Args:
        items: iterable of frames (info dicts by default).
        scene: ``scene(item)`` -> scene key (default ``item['scene_name']``).
        time: ``time(item)`` -> sort key (default ``item['timestamp']``); the sort is stable, so
            frames with equal times keep their input order. ``None``: keep the input order.

    Returns:
        ``OrderedDict {scene: [item, ...]}``.
    """
    out: OrderedDict = OrderedDict()
    for item in items:
        out.setdefault(scene(item), []).append(item)
    if time is not None:
        for frames in out.values():
            frames.sort(key=time)
    return out
