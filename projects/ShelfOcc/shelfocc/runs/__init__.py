"""End-to-end orchestration: semantics -> depth -> label engine, per scene, local or on Ray."""
from shelfocc.runs.config import STAGES, PipelineConfig
from shelfocc.runs.runner import run_local, run_pipeline, run_ray, run_scene
from shelfocc.runs.status import read_status

__all__ = ['STAGES', 'PipelineConfig', 'read_status', 'run_local', 'run_pipeline', 'run_ray', 'run_scene']
