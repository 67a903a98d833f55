"""Settings of the end-to-end pipeline (semantics -> depth -> label engine), one dataclass."""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

from shelfocc.foundation.grounded_sam import GroundedSAMConfig
from shelfocc.labelgen.config import EngineConfig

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
        engine_overrides: nested overrides for the engine config.
        engine: a built :class:`~shelfocc.labelgen.config.EngineConfig`; when set it is used as it
            is and ``engine_config`` / ``engine_overrides`` are ignored.
        device: ``auto``, ``cuda`` or ``cpu`` for the foundation models.
        overwrite: recompute finished stages.
        max_retries: extra attempts for a failed scene (bad input data is never retried).
        progress: tqdm bars.
        estimate_quality: after the labels, record the GT-free label-quality estimate
            (:mod:`shelfocc.labelgen.quality`) of the label set and of each scene in ``meta.json``.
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
    engine: EngineConfig | None = None
    device: str = 'auto'
    overwrite: bool = False
    max_retries: int = 1
    progress: bool = True
    estimate_quality: bool = False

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
        """The settings as nested dicts."""
        return asdict(self)


def engine_config(cfg: PipelineConfig) -> EngineConfig:
    """The validated label engine configuration of ``cfg``."""
    if cfg.engine is not None:
        return cfg.engine.validate()
    from shelfocc.runs.options import engine_config_from
    return engine_config_from(cfg.engine_config, dict(cfg.engine_overrides) or None)
