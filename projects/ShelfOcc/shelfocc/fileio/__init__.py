"""File formats, paths and atomic writes: everything that touches disk outside the mm layer.

* :mod:`.files`: atomic writes, Occ3D ``labels.npz``, depth ``.npz``, semantic ``.png`` and instance
  ``.inst.png`` caches,
  pickles and JSON, :class:`InputError`.
* :mod:`.infos`: the engine's input contract (v2-style info files) parsed into ordered scenes.
"""
from shelfocc.fileio.files import (
    NPZ_ERRORS,
    InputError,
    atomic_path,
    image_size,
    load_depth,
    load_instances,
    load_json,
    load_labels,
    load_pickle,
    load_semantics,
    save_depth,
    save_instances,
    save_labels,
    save_npz,
    save_semantics,
    write_bytes,
    write_json,
    write_pickle,
)

__all__ = [
    'NPZ_ERRORS', 'InputError', 'atomic_path', 'image_size', 'load_depth', 'load_instances', 'load_json', 'load_labels',
    'load_pickle', 'load_semantics', 'save_depth', 'save_instances', 'save_labels', 'save_npz', 'save_semantics',
    'write_bytes',
    'write_json', 'write_pickle',
]
