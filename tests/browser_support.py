"""Headless Chromium (Debian's chromium and chromium-driver) driven by selenium, for the web page's
tests; a test skips, with one line, only where the browser or selenium is not installed."""

from __future__ import annotations

import contextlib
import shutil
import tempfile
import time
from pathlib import Path

import pytest

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1300,1250")


@contextlib.contextmanager
def chromium():
    """A selenium driver of a fresh headless Chromium (its own profile directory, removed after)."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install -e '.[test]')")
    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        pytest.skip("no Chromium: apt-get install chromium chromium-driver")
    profile = tempfile.mkdtemp(prefix="roost-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in FLAGS + (f"--user-data-dir={profile}",):
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def data(driver, element_id: str = "values") -> dict:
    """The data-* attributes of an element, as the page wrote them (strings)."""
    return driver.execute_script("return Object.assign({}, document.getElementById(arguments[0]).dataset)",
                                 element_id)


def wait_http(url: str, timeout: float = 60.0) -> bool:
    """True once ``url`` answers (a server started alongside prints its address before it listens)."""
    import urllib.error
    import urllib.request

    def up() -> bool:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return True
        except (urllib.error.URLError, OSError):
            return False
    return bool(wait_for(up, timeout, 0.2))


def wait_for(predicate, timeout: float, period: float = 0.1):
    """predicate()'s first truthy value within timeout wall s, else None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period)
    return None
