"""Loading Hugging Face models from a hub id or a ``save_pretrained`` folder (lazy imports)."""
from __future__ import annotations

import logging
import os
from types import ModuleType
from typing import Any

logger = logging.getLogger(__name__)


def require_transformers() -> ModuleType:
    try:
        import transformers
    except ImportError:
        raise ImportError('the foundation-model stages need transformers: '
                          'pip install -r requirements/labelgen.txt') from None
    return transformers


def from_pretrained(cls: type, name_or_dir: str, **kwargs: Any) -> Any:
    """``cls.from_pretrained`` that never touches the network for a local folder.

    A folder (model plus processor written by ``save_pretrained``) loads with
    ``local_files_only=True``; anything else is a hub id, resolved by ``huggingface_hub`` (its
    cache, or a download unless ``HF_HUB_OFFLINE=1``).
    """
    if os.path.isdir(name_or_dir):
        kwargs.setdefault('local_files_only', True)
    elif os.path.sep in name_or_dir and not name_or_dir.count('/') == 1:
        raise FileNotFoundError(f'{name_or_dir}: not a folder and not a hub id (owner/name)')
    logger.info('loading %s from %s', cls.__name__, name_or_dir)
    return cls.from_pretrained(name_or_dir, **kwargs)


#: ``precision`` settings of the foundation-model stages: the autocast dtype of each (None: float32, no autocast)
PRECISIONS = {'fp32': None, 'bf16': 'bfloat16', 'fp16': 'float16'}


def autocast(device: str, precision: str) -> Any:
    """The context a model pass runs in: ``torch.autocast`` of ``device``'s type to ``precision``'s dtype
    (:data:`PRECISIONS`), or a no-op for ``'fp32'`` (the passes are then exactly the float32 ones).

    Raises ``ValueError`` for an unknown precision or a device type without autocast."""
    import contextlib

    import torch
    if precision not in PRECISIONS:
        raise ValueError(f'precision must be one of {", ".join(PRECISIONS)}, got {precision!r}')
    if PRECISIONS[precision] is None:
        return contextlib.nullcontext()
    device_type = str(device).split(':')[0]
    if not torch.amp.is_autocast_available(device_type):
        raise ValueError(f'precision {precision!r}: torch has no autocast for device {device!r}')
    return torch.autocast(device_type, dtype=getattr(torch, PRECISIONS[precision]))


def resolve_device(device: str | None) -> str:
    import torch
    if device in (None, '', 'auto'):
        return 'cuda' if torch.cuda.is_available() else 'cpu'
    if device.startswith('cuda') and not torch.cuda.is_available():
        raise RuntimeError(f'device {device!r} requested but CUDA is not available')
    return device
