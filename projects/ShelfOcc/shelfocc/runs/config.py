"""Settings of the end-to-end pipeline (semantics -> depth -> label engine), one dataclass."""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

from shelfocc.foundation.grounded_sam import GroundedSAMConfig

STAGES = ('semantics', 'depth', 'labels')


@dataclass
class PipelineConfig:
    """Everything a scene needs; picklable (it travels to Ray workers).

    Attributes:
        data_root: root the info file's image paths are relative to.
        info_file: v2 info pickle (``tools/create_data.py`` output).
        work_dir: run folder; default roots below live under it.
        semantic_root: semantic cache root (default ``<work_dir>/cache/semantics``).
        depth_root: depth cache root (default ``<work_dir>/cache/depth``).
        label_dir: label engine output (default ``<work_dir>/labels``).
        stages: stages to run, in order, from ``semantics``, ``depth``, ``labels``.
        semantics: GroundedSAM settings.
        depth_model: ``mapanything``, ``depth-anything`` or ``depth-pro``.
        depth_checkpoint: hub id or folder (None: the model's default).
        depth_window: views per MapAnything call (None: its default).
        map_size: ``(h, w)`` of both caches; None: ``map_scale`` times the image size.
        map_scale: cache size / image size.
        engine_config: label engine config file (None: engine defaults).
        engine_overrides: dotted ``key=value`` overrides for the engine config.
        device: ``auto``, ``cuda`` or ``cpu`` for the foundation models.
        overwrite: recompute finished stages.
        max_retries: extra attempts for a failed scene.
        progress: tqdm bars.
        inject_failures: testing aid, ``{scene: n}``: the depth stage of that scene fails on its
            first ``n`` attempts (exercises retries and the no-half-written-output guarantee).
        inject_kind: how an injected failure fails: ``raise`` (an exception) or ``exit`` (the
            worker process dies, as on a node failure; use with the Ray launcher only).
    """

    data_root: str
    info_file: str
    work_dir: str
    semantic_root: str | None = None
    depth_root: str | None = None
    label_dir: str | None = None
    stages: tuple = STAGES
    semantics: GroundedSAMConfig = field(default_factory=GroundedSAMConfig)
    depth_model: str = 'mapanything'
    depth_checkpoint: str | None = None
    depth_window: int | None = None
    map_size: tuple | None = None
    map_scale: float = 0.5
    engine_config: str | None = None
    engine_overrides: dict = field(default_factory=dict)
    device: str = 'auto'
    overwrite: bool = False
    max_retries: int = 1
    progress: bool = True
    inject_failures: dict = field(default_factory=dict)
    inject_kind: str = 'raise'

    def __post_init__(self):
        self.semantic_root = self.semantic_root or os.path.join(self.work_dir, 'cache', 'semantics')
        self.depth_root = self.depth_root or os.path.join(self.work_dir, 'cache', 'depth')
        self.label_dir = self.label_dir or os.path.join(self.work_dir, 'labels')
        self.stages = tuple(self.stages)
        bad = [s for s in self.stages if s not in STAGES]
        if bad:
            raise ValueError(f'unknown stages {bad}; choose from {STAGES}')
        self.stages = tuple(s for s in STAGES if s in self.stages)
        self.semantics.device = self.device if self.semantics.device == 'auto' else self.semantics.device

    def to_dict(self) -> dict:
        return asdict(self)
