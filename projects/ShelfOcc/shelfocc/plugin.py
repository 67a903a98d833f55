"""Deprecated alias of :mod:`shelfocc.mm`, kept so that configs naming ``shelfocc.plugin`` in
``custom_imports`` keep working. New configs name ``shelfocc.mm``.
"""
import warnings

from shelfocc.mm import *  # noqa: F401,F403  (registration)
from shelfocc.mm import __all__  # noqa: F401

warnings.warn('shelfocc.plugin is deprecated; name shelfocc.mm in custom_imports', DeprecationWarning,
              stacklevel=2)
