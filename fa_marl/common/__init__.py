"""Helpers every layer needs, written once: atomic files, hashing, JSON conversion, code
versions and checkpoint manifests. This package imports nothing else from ``fa_marl`` except
``fa_marl.__version__`` (lazily), so any module may use it."""
