"""vsdrake's exception family: every error vsdrake raises for bad input is a :class:`VsdrakeError`.

Each class also derives from the built-in exception it refines (``ValueError``, ``TypeError``, ...), so
``except ValueError`` keeps working. The message says what is wrong and what is valid.

- :class:`InvalidArgumentError` (``ValueError``): an argument out of its domain (a negative time, a
  NaN joint, an unknown method name);
- :class:`InvalidTypeError` (``TypeError``): an argument of the wrong kind;
- :class:`vsdrake.config.ConfigError` (``ValueError``): a configuration (YAML, ``--set``, scenario options)
  that does not match its schema; the domain-specific errors (``FeatureError``, ``UnreachablePoseError``,
  ``SweepError``, ...) subclass these.
"""

from __future__ import annotations

__all__ = ["VsdrakeError", "InvalidArgumentError", "InvalidTypeError"]


class VsdrakeError(Exception):
    """Base of every exception vsdrake raises on purpose."""


class InvalidArgumentError(VsdrakeError, ValueError):
    """An argument outside its valid domain."""


class InvalidTypeError(VsdrakeError, TypeError):
    """An argument of the wrong type."""
