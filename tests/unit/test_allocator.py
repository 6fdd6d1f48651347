"""The command line's allocator setting: glibc's mallopt, applied or reported as not applied."""

from __future__ import annotations

import platform
import sys

import pytest

from radiometry.allocator import retain_freed_memory


def test_reports_whether_the_settings_took_effect():
    assert isinstance(retain_freed_memory(), bool)


@pytest.mark.skipif(not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
                    reason="mallopt is glibc's")
def test_glibc_accepts_the_settings():
    assert retain_freed_memory() is True
