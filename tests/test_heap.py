"""``keep_freed_memory``: glibc's thresholds set on import of the envs, and the opt-out."""

from __future__ import annotations

import ctypes.util
import platform

import pytest

from fa_marl.common.heap import keep_freed_memory

glibc = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only"
)


@glibc
def test_the_thresholds_are_accepted_by_glibc():
    """mallopt answers 0 for a parameter number or a value it rejects."""
    assert ctypes.util.find_library("c")
    assert keep_freed_memory() is True


def test_the_opt_out_leaves_the_defaults(monkeypatch):
    monkeypatch.setenv("FA_MARL_KEEP_FREED_MEMORY", "0")
    assert keep_freed_memory() is False
