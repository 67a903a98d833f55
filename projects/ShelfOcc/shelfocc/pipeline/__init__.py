"""End-to-end orchestration: semantics -> depth -> label engine, per scene, local or on Ray."""
from .config import STAGES, PipelineConfig
from .runner import run_local, run_pipeline, run_ray, run_scene
from .status import read_status

__all__ = ['STAGES', 'PipelineConfig', 'read_status', 'run_local', 'run_pipeline', 'run_ray', 'run_scene']
