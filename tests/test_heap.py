"""``keep_freed_memory``: glibc's thresholds, and when it leaves malloc alone."""

from __future__ import annotations

import platform

import pytest

from fa_marl.common.heap import keep_freed_memory

glibc = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only"
)


@pytest.fixture
def clean_environment(monkeypatch):
    for name in ("FA_MARL_KEEP_FREED_MEMORY", "GLIBC_TUNABLES", "MALLOC_TRIM_THRESHOLD_"):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


@glibc
def test_the_thresholds_are_accepted_by_glibc(clean_environment):
    """mallopt answers 0 for a parameter number or a value it rejects."""
    assert keep_freed_memory() is True


@pytest.mark.parametrize(
    "name, value",
    [
        ("FA_MARL_KEEP_FREED_MEMORY", "0"),
        ("GLIBC_TUNABLES", "glibc.malloc.trim_threshold=1000000"),
        ("MALLOC_TRIM_THRESHOLD_", "1000000"),
    ],
)
def test_it_leaves_malloc_alone_when_told_or_already_tuned(clean_environment, name, value):
    clean_environment.setenv(name, value)
    assert keep_freed_memory() is False
