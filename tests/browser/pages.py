"""Helpers of the viewer tests: servers on free ports, browser-test marking, waiting on conditions, projections."""

from __future__ import annotations

import contextlib
import time
import urllib.request
from collections.abc import Callable, Iterator

import numpy as np
import pinocchio as pin
import pytest

from qpreach.viewer import serve

from .chromium import CHROMIUM


def browser_test(function):
    """Mark a test ``browser``; skip it, saying why, only where Debian's chromium is not installed."""
    skip = pytest.mark.skipif(
        not CHROMIUM.exists(), reason=f"{CHROMIUM} missing: apt-get install -y chromium"
    )
    return pytest.mark.browser(skip(function))


@contextlib.contextmanager
def running(*args, **kwargs) -> Iterator[object]:
    """A viewer (``serve(..., block=False)``) on a free port, stopped afterwards."""
    kwargs.setdefault("port", 0)
    kwargs.setdefault("log", lambda message: None)
    viewer = serve(*args, block=False, **kwargs)
    try:
        yield viewer
    finally:
        viewer.stop()


def wait_until(condition: Callable[[], object], timeout: float = 20.0) -> bool:
    """Poll ``condition`` until it is true or ``timeout`` s have passed; its last value as a bool."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return bool(condition())


def page_of(url: str) -> str:
    with urllib.request.urlopen(url, timeout=10) as response:
        assert response.status == 200
        return response.read().decode(errors="replace")


def only_client(server):
    """The one browser connected to ``server``, once it has reported its camera."""
    assert wait_until(lambda: len(server.get_clients()) == 1)
    client = next(iter(server.get_clients().values()))
    assert wait_until(lambda: client.camera.update_timestamp != 0.0)
    return client


def in_view(camera, points: np.ndarray) -> np.ndarray:
    """Image coordinates ``(N, 2)`` of world ``points`` in a Viser camera, scaled so that the picture's edges
    are ±1: a pinhole looking along the camera's +z (OpenCV axes, ``P_world = R p_camera + t`` with ``R``
    from the camera's ``wxyz``), vertical field of view ``fov``, width / height ``aspect``. Points behind
    the camera get infinite coordinates."""
    w, x, y, z = (float(v) for v in camera.wxyz)
    rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
    local = (np.asarray(points) - np.asarray(camera.position)) @ rotation
    depth = local[:, 2]
    tan_v = np.tan(0.5 * float(camera.fov))
    tan_h = tan_v * float(camera.aspect)
    with np.errstate(divide="ignore", invalid="ignore"):
        image = np.stack([local[:, 0] / depth / tan_h, local[:, 1] / depth / tan_v], axis=1)
    image[depth <= 0] = np.inf
    return image


def labelled_input(page, label: str):
    """The input of the Viser control labelled ``label`` (Viser's text inputs do not link their label)."""
    row = (
        page.locator("label", has_text=label)
        .filter(has_text=label)
        .locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")
    )
    return row.locator("input").first
