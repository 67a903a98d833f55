"""Runs: one plan, one scene step, one status record per scene, one output writer.

semantics -> depth -> labels per scene, in this process, a process pool or on Ray
(:func:`run_pipeline`); the label tool runs the ``labels`` stage alone through the same path
(:func:`run_labels`).
"""
from shelfocc.runs.config import STAGES, PipelineConfig
from shelfocc.runs.labels import label_file
from shelfocc.runs.plan import RunPlan, build_plan
from shelfocc.runs.runner import RunSummary, execute, run_labels, run_local, run_pipeline, run_ray
from shelfocc.runs.stages import STAGE_FUNCS, run_scene
from shelfocc.runs.status import read_status

__all__ = ['STAGES', 'STAGE_FUNCS', 'PipelineConfig', 'RunPlan', 'RunSummary', 'build_plan', 'execute',
           'label_file', 'read_status', 'run_labels', 'run_local', 'run_pipeline', 'run_ray', 'run_scene']
