"""Assembling renders into figures: titles, side-by-side panels, legends, PNG output (OpenCV)."""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from shelfocc.core.classes import OCC3D_NUSCENES, ClassSet
from shelfocc.vis.palette import DIFF_BGR, DIFF_CATEGORIES, class_palette_bgr

_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX


def titled(img: np.ndarray, title: str, height: int = 24) -> np.ndarray:
    """``img`` with a black title bar of ``height`` pixels on top."""
    import cv2
    bar = np.zeros((height, img.shape[1], 3), dtype=np.uint8)
    cv2.putText(bar, title, (4, height - 7), _FONT, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([bar, img])


def hstack(images: Sequence[np.ndarray], gap: int = 4) -> np.ndarray:
    """Panels side by side, top-aligned, separated by ``gap`` black columns."""
    h = max(im.shape[0] for im in images)
    out = []
    for i, im in enumerate(images):
        if im.shape[0] < h:
            im = np.vstack([im, np.zeros((h - im.shape[0],) + im.shape[1:], dtype=np.uint8)])
        if i:
            out.append(np.zeros((h, gap, 3), dtype=np.uint8))
        out.append(im)
    return np.hstack(out)


def legend(entries: Sequence[str], colours: ArrayLike, width: int, row_h: int = 18,
           columns: int | None = None) -> np.ndarray:
    """A legend strip: a colour swatch and a name per entry, laid out in ``columns`` columns.

    Args:
        entries: names; colours: ``(K, 3)`` BGR.
    """
    import cv2
    k = len(entries)
    columns = columns or max(1, width // 150)
    rows = (k + columns - 1) // columns
    img = np.zeros((rows * row_h + 4, width, 3), dtype=np.uint8)
    cw = width // columns
    for i, (name, c) in enumerate(zip(entries, colours)):
        r, q = divmod(i, columns)
        x, y = q * cw + 4, r * row_h + 2
        cv2.rectangle(img, (x, y + 2), (x + 12, y + row_h - 4), tuple(int(v) for v in c), -1)
        cv2.rectangle(img, (x, y + 2), (x + 12, y + row_h - 4), (128, 128, 128), 1)
        cv2.putText(img, name, (x + 16, y + row_h - 5), _FONT, 0.4, (230, 230, 230), 1, cv2.LINE_AA)
    return img


def class_legend(width: int, classes: Iterable[int] | None = None, class_set: ClassSet | None = None) -> np.ndarray:
    """Legend of the label ids ``classes`` of ``class_set`` (default Occ3D-nuScenes; all labels but free)
    in its palette's colours."""
    class_set = class_set or OCC3D_NUSCENES
    classes = list(class_set.semantic_ids) if classes is None else list(classes)
    return legend([class_set.names[c] for c in classes], class_palette_bgr(class_set)[classes], width)


def diff_legend(width: int, counts: Sequence[int] | None = None) -> np.ndarray:
    """Legend of the difference-map categories, with voxel counts when given."""
    names = [n.replace('_', ' ') + ('' if counts is None else f' ({int(c)})')
             for n, c in zip(DIFF_CATEGORIES, counts if counts is not None else [0] * 4)]
    return legend(names, DIFF_BGR, width, columns=min(4, max(1, width // 150)))


def with_legend(img: np.ndarray, strip: np.ndarray) -> np.ndarray:
    """``img`` with a legend strip below (the strip is padded or cropped to the image width)."""
    w = img.shape[1]
    if strip.shape[1] < w:
        strip = np.hstack([strip, np.zeros((strip.shape[0], w - strip.shape[1], 3), np.uint8)])
    return np.vstack([img, strip[:, :w]])


def encode_png(img: np.ndarray) -> bytes:
    """PNG bytes of a BGR ``uint8`` image."""
    import cv2
    ok, buf = cv2.imencode('.png', np.ascontiguousarray(img))
    if not ok:
        raise OSError('PNG encoding failed')
    return buf.tobytes()


def save_png(path: str, img: np.ndarray) -> None:
    """Write a BGR image as PNG, atomically (:func:`shelfocc.fileio.write_bytes`)."""
    from shelfocc.fileio import write_bytes
    write_bytes(path, encode_png(img))
