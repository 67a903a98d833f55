"""Moving or stationary: multi-frame evidence on the dynamic-class objects of a sequence.

The paper puts every dynamic-class pixel back one frame at a time, so a parked car is a one-sided,
single-frame shell in every frame. Here each object seen in one frame (an *instance*: a mask of the
segmenter, or a 3D connected component of the frame's dynamic voxels) is tested against the other
frames of the sequence, in the scene's global grid:

* a voxel of the instance that other frames' rays **end in** with the same class is occupied at their
  times too;
* a voxel that other frames' rays **pass through** is free at their times.

Per voxel ``r = h / (h + p)`` with ``h`` the dynamic hits of the frames at least ``min_gap`` seconds away
(a slow, long object still covers part of its place a frame later) and ``p`` the passes of all
frames (the frame's own rays end on the object's visible side and so hardly pass its voxels). An
instance's *score* is the mean of ``r`` over its points in voxels with evidence (``h + p > 0``). A
stationary object scores near 1 (every frame that sees the place sees it occupied), a moving one near
0 (the place is free road at the other frames' times). An instance is stationary when its score is at
least ``min_score``, at least ``min_evidence`` of its points have evidence and at least ``min_frames``
other frames hit it; otherwise it stays per frame (the paper's handling, the safe side: a moving object
fused over the sequence would smear along its path).

:func:`frame_votes` (the label engine's default, ``motion.vote='frames'``) scores by the frames instead of the
points: each other frame (``min_gap`` away) that saw enough of the place gives one ratio of its hits to its
hits and passes there, and the score is their median. A long object moving slower than its length per
``min_gap`` still covers part of its place in the frames next to its own, with many hits, which outweigh the
frames that see the place free in the pooled ratio, but are only one or two votes among many.

Pure numpy / numba, no file I/O; the label engine's adapter is :mod:`shelfocc.labelgen.motion`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

#: the 13 neighbour offsets of a 26-neighbourhood with a positive first non-zero component
_HALF26 = np.array([(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                    if (dx, dy, dz) > (0, 0, 0)], dtype=np.int64)


@nb.njit(cache=True)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@nb.njit(cache=True)
def _union_pairs(parent, a, b):
    for k in range(a.shape[0]):
        ra, rb = _find(parent, a[k]), _find(parent, b[k])
        if ra != rb:
            if ra < rb:
                parent[rb] = ra
            else:
                parent[ra] = rb


def voxel_components(keys: np.ndarray, shape: tuple) -> np.ndarray:
    """26-connected components of a set of voxels.

    Args:
        keys: ``(K,) int64`` sorted, unique C-order flat indices into a grid of ``shape``.
        shape: ``(X, Y, Z)``.

    Returns:
        ``(K,) int64`` component id of each voxel, ``0 .. C-1`` in the order of each component's
        smallest key.
    """
    keys = np.asarray(keys, dtype=np.int64)
    if keys.ndim != 1 or (len(keys) > 1 and np.any(np.diff(keys) <= 0)):
        raise ValueError('keys must be a sorted 1-D array of unique flat indices')
    nx, ny, nz = (int(s) for s in shape)
    n = len(keys)
    if n == 0:
        return np.zeros(0, np.int64)
    ijk = np.stack(np.unravel_index(keys, (nx, ny, nz)), axis=1)
    parent = np.arange(n, dtype=np.int64)
    dims = np.array([nx, ny, nz])
    for off in _HALF26:
        nb_ijk = ijk + off
        inside = np.all((nb_ijk >= 0) & (nb_ijk < dims), axis=1)
        src = np.flatnonzero(inside)
        nk = np.ravel_multi_index(tuple(nb_ijk[src].T), (nx, ny, nz))
        pos = np.minimum(np.searchsorted(keys, nk), n - 1)
        hit = keys[pos] == nk
        _union_pairs(parent, src[hit], pos[hit])
    _, comp = np.unique(_roots(parent), return_inverse=True)
    return comp.astype(np.int64)


@nb.njit(cache=True)
def _roots(parent):
    out = np.empty(parent.shape[0], np.int64)
    for i in range(parent.shape[0]):
        out[i] = _find(parent, i)
    return out


@dataclass
class InstanceEvidence:
    """Per-instance multi-frame evidence (arrays of length ``num_instances``)."""
    score: np.ndarray          #: (I,) float64 mean of h / (h + p) over the points with evidence; nan without
    evidence: np.ndarray       #: (I,) float64 share of the instance's points in voxels with evidence
    other_frames: np.ndarray   #: (I,) int64 most other frames with dynamic hits in one of its voxels
    points: np.ndarray         #: (I,) int64 points of the instance


def _points_in_grid(flat, instance, frame, strided, labels) -> tuple:
    """The per-point arrays of the evidence functions, checked for one length, of the points inside the grid
    (``flat >= 0``): ``(frame, flat, instance, strided, labels)`` as int64 (strided bool); ``labels`` None
    is one class."""
    flat = np.asarray(flat, np.int64)
    n = len(flat)
    if labels is None:
        labels = np.zeros(n, np.int64)
    for name, a in (('instance', instance), ('frame', frame), ('strided', strided), ('labels', labels)):
        if len(a) != n:
            raise ValueError(f'{name} has {len(a)} entries for {n} points')
    ok = flat >= 0
    return (np.asarray(frame, np.int64)[ok], flat[ok], np.asarray(instance, np.int64)[ok],
            np.asarray(strided, bool)[ok], np.asarray(labels, np.int64)[ok])


def instance_evidence(flat: np.ndarray, instance: np.ndarray, frame: np.ndarray, strided: np.ndarray,
                      passes: np.ndarray, num_instances: int, labels: np.ndarray | None = None,
                      frame_times: np.ndarray | None = None, min_gap: float = 0.0) -> InstanceEvidence:
    """Multi-frame evidence of each instance from the voxel counts of the whole sequence.

    Hits count only from points of the same class (a parked car does not confirm the cyclist riding past
    it) and from frames at least ``min_gap`` (s) from the instance's own frame: an object that moves slower
    than its own length per frame still covers part of its place in the next frame, and those hits are no
    evidence of standing still. Passes count from every frame (one traversal of all rays); a near frame's
    rays passing the place is evidence of motion.

    Args:
        flat: ``(N,) int64`` global-grid flat voxel index of every dynamic-class point of the sequence
            (-1: outside the grid; such points count for nothing).
        instance: ``(N,) int64`` instance of each point, ``0 .. num_instances-1`` (an instance lies
            in one frame).
        frame: ``(N,) int64`` frame of each point, ``0 .. F-1``.
        strided: ``(N,) bool`` the point's pixel is on the ray lattice whose passes are ``passes``:
            hits are counted on the same rays.
        passes: ``(V,) int`` passes of the lattice rays of all frames per global voxel.
        num_instances: number of instances.
        labels: ``(N,)`` class of each point (default: one class).
        frame_times: ``(F,) float64`` time of each frame (s); default: the frame index.
        min_gap: hits of frames less than this far in time from the point's frame are not counted.
    """
    f, fl, ins, st, lab = _points_in_grid(flat, instance, frame, strided, labels)
    nv = passes.size
    key = lab * nv + fl  # (class, voxel)
    n_f = int(f.max()) + 1 if len(f) else 0
    times = np.arange(n_f, dtype=np.float64) if frame_times is None else np.asarray(frame_times, np.float64)
    if len(times) < n_f:
        raise ValueError(f'frame_times has {len(times)} entries for {n_f} frames')
    n_key = int(key.max()) + 1 if len(key) else 1
    # per (frame, class, voxel): lattice hits; what the frames near each frame add there; totals per key
    pair, inv = np.unique(f * n_key + key, return_inverse=True)
    pair_hits = np.bincount(inv, weights=st, minlength=len(pair))
    near_hits, near_frames = _near_sums(pair, pair_hits, n_key, times, min_gap)
    keys, kinv = np.unique(pair % n_key, return_inverse=True)
    key_hits = np.bincount(kinv, weights=pair_hits, minlength=len(keys))
    key_frames = np.bincount(kinv, minlength=len(keys))
    h = key_hits[kinv][inv] - near_hits[inv]
    p = np.asarray(passes).reshape(-1)[fl].astype(np.float64)
    e = h + p
    has = e > 0
    r = np.where(has, h / np.where(has, e, 1.0), 0.0)
    n_has = np.bincount(ins, weights=has, minlength=num_instances)
    s = np.bincount(ins, weights=r, minlength=num_instances)
    others = np.zeros(num_instances, np.int64)
    np.maximum.at(others, ins, key_frames[kinv][inv] - near_frames[inv])
    inst_all = np.asarray(instance, np.int64)
    full = np.bincount(inst_all[inst_all >= 0], minlength=num_instances)
    with np.errstate(invalid='ignore', divide='ignore'):
        score = np.where(n_has > 0, s / np.maximum(n_has, 1), np.nan)
        evidence = np.where(full > 0, n_has / np.maximum(full, 1), 0.0)  # points outside the grid have none
    return InstanceEvidence(score=score, evidence=evidence, other_frames=others, points=full)


def _near_sums(pair: np.ndarray, pair_hits: np.ndarray, nv: int, times: np.ndarray, min_gap: float) -> tuple:
    """Per ``(frame, key)`` pair (sorted ``frame * nv + key``): the hits and the number of frames with points
    at that key, over the frames less than ``min_gap`` from the pair's frame (itself included)."""
    hits = pair_hits.astype(np.float64).copy()
    frames = np.ones(len(pair), np.int64)
    pf, pv = pair // nv, pair % nv
    bounds = np.searchsorted(pf, np.arange(len(times) + 1))
    for fi in range(len(times)):
        lo, hi = bounds[fi], bounds[fi + 1]
        if lo == hi:
            continue
        for g in np.flatnonzero(np.abs(times - times[fi]) < min_gap):
            if g == fi:
                continue
            q = g * nv + pv[lo:hi]
            pos = np.minimum(np.searchsorted(pair, q), len(pair) - 1)
            m = pair[pos] == q
            hits[lo:hi][m] += pair_hits[pos[m]]
            frames[lo:hi][m] += 1
    return hits, frames


@nb.njit(cache=True)
def _frame_votes(pair_inst, pair_key, pair_vox, pair_n, hits_kf, passes_uf, inst_frame, times, min_gap,
                 num_instances):
    n_f = hits_kf.shape[1]
    h = np.zeros((num_instances, n_f))
    p = np.zeros((num_instances, n_f))
    seen = np.zeros(num_instances)  # points in voxels with evidence from an allowed frame
    seen_f = np.zeros((num_instances, n_f))  # ... from each frame
    for q in range(pair_inst.shape[0]):
        i, k, u, c = pair_inst[q], pair_key[q], pair_vox[q], pair_n[q]
        t = times[inst_frame[i]]
        any_ev = False
        for g in range(n_f):
            if abs(times[g] - t) < min_gap:
                continue
            hg, pg = hits_kf[k, g], passes_uf[u, g]
            h[i, g] += c * hg
            p[i, g] += c * pg
            if hg + pg > 0:
                any_ev = True
                seen_f[i, g] += c
        if any_ev:
            seen[i] += c
    return h, p, seen, seen_f


def frame_votes(flat: np.ndarray, instance: np.ndarray, frame: np.ndarray, strided: np.ndarray,
                frame_passes: np.ndarray, voxels: np.ndarray, num_instances: int, labels: np.ndarray | None = None,
                frame_times: np.ndarray | None = None, min_gap: float = 0.0, min_share: float = 0.0
                ) -> InstanceEvidence:
    """Multi-frame evidence of each instance, frame by frame: each other frame votes.

    :func:`instance_evidence` pools the hits and passes of every other frame, so a long object moving slower
    than its own length per ``min_gap`` (a bus at 8 m/s is 11.5 m long: a frame 1.2 s later still covers a
    third of its place, with many points) outweighs the frames that see its place free. Here each frame
    ``g`` at least ``min_gap`` from the instance's gives one ratio ``r_g = H_g / (H_g + P_g)`` (``H_g``: the
    hits of ``g``'s points of the instance's group in the instance's voxels, ``P_g``: ``g``'s passes there,
    both summed over the instance's points), and the score is the **median** of ``r_g`` over the frames
    with evidence (``H_g + P_g > 0``) on at least ``min_share`` of the instance's points: stationary when most
    of the frames that saw its place saw it occupied.

    Args:
        flat, instance, frame, strided, labels, frame_times, min_gap: as :func:`instance_evidence`.
        frame_passes: ``(U, F) int`` the passes of each frame's lattice rays at each of the voxels ``voxels``.
        voxels: ``(U,) int64`` sorted global-grid flat indices: every voxel of ``flat`` (>= 0) is one of them.
        min_share: a frame votes only where its evidence covers at least this share of the instance's points
            (a frame that saw a sliver of the object's place is not a witness of it).
        num_instances: number of instances.
    """
    f, fl, ins, st, lab = _points_in_grid(flat, instance, frame, strided, labels)
    frame_passes = np.asarray(frame_passes)
    n_f = frame_passes.shape[1]
    times = np.arange(n_f, dtype=np.float64) if frame_times is None else np.asarray(frame_times, np.float64)
    if frame_passes.ndim != 2 or frame_passes.shape[0] != len(voxels) or len(times) != n_f:
        raise ValueError(f'frame_passes must be (len(voxels), F) with F frame times, got {frame_passes.shape} '
                         f'for {len(voxels)} voxels and {len(times)} times')
    u = np.searchsorted(voxels, fl)
    if len(fl) and (np.any(u >= len(voxels)) or np.any(voxels[np.minimum(u, len(voxels) - 1)] != fl)):
        raise ValueError('voxels must hold every voxel of flat')
    key_full = lab * (int(voxels[-1]) + 1 if len(voxels) else 1) + fl
    keys, kidx = np.unique(key_full, return_inverse=True)
    hits_kf = np.zeros((len(keys), n_f))
    np.add.at(hits_kf, (kidx, f), st.astype(np.float64))
    # (instance, key) pairs with their point counts; an instance lies in one frame
    pk = ins * len(keys) + kidx
    pairs, pinv, pn = np.unique(pk, return_inverse=True, return_counts=True)
    pair_inst, pair_key = pairs // len(keys), pairs % len(keys)
    pair_vox = np.zeros(len(pairs), np.int64)
    pair_vox[pinv] = u
    inst_frame = np.zeros(num_instances, np.int64)
    inst_frame[ins] = f
    h, p, seen, seen_f = _frame_votes(pair_inst, pair_key, pair_vox, pn.astype(np.float64), hits_kf,
                                      np.ascontiguousarray(frame_passes, np.float64), inst_frame, times,
                                      float(min_gap), int(num_instances))
    ev = h + p
    inst_all = np.asarray(instance, np.int64)
    full = np.bincount(inst_all[inst_all >= 0], minlength=num_instances)
    # a frame votes where it has evidence on at least min_share of the instance's points
    has = (ev > 0) & (seen_f >= min_share * np.maximum(full, 1)[:, None])
    with np.errstate(invalid='ignore', divide='ignore'):
        r = np.where(has, h / np.where(ev > 0, ev, 1.0), np.nan)
    score = np.full(num_instances, np.nan)
    rows = np.flatnonzero(has.any(axis=1))
    if len(rows):
        score[rows] = np.nanmedian(r[rows], axis=1)
    with np.errstate(invalid='ignore', divide='ignore'):
        evidence = np.where(full > 0, seen / np.maximum(full, 1), 0.0)
    return InstanceEvidence(score=score, evidence=evidence, other_frames=(h > 0).sum(axis=1).astype(np.int64),
                            points=full)


def stationary_instances(ev: InstanceEvidence, min_score: float, min_evidence: float, min_frames: int
                         ) -> np.ndarray:
    """``(I,) bool`` instances judged stationary (see the module docstring)."""
    score = np.nan_to_num(ev.score, nan=-1.0)
    return (score >= min_score) & (ev.evidence >= min_evidence) & (ev.other_frames >= min_frames)
