"""Headless Debian chromium driven by Playwright (never a downloaded browser), one fresh profile per launch.

WebGL: chromium renders the three.js canvas in software through ANGLE on SwiftShader (``--use-angle=
swiftshader``); ``--enable-unsafe-swiftshader`` keeps that fallback allowed on versions that would otherwise
refuse software WebGL. ``--disable-gpu`` only disables the hardware GPU process path.
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)


@contextlib.contextmanager
def browser_page(width: int = 1600, height: int = 1000) -> Iterator[object]:
    """A Playwright page of a fresh headless chromium (temporary user-data dir, removed afterwards)."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="qpreach-chromium-") as profile, sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            profile,
            executable_path=str(CHROMIUM),
            headless=True,
            args=list(FLAGS),
            viewport={"width": width, "height": height},
        )
        try:
            yield context.pages[0] if context.pages else context.new_page()
        finally:
            context.close()


def wait_for_scene(page, viewer, timeout: float = 20.0) -> None:
    """Wait until the page is connected to ``viewer`` and its WebGL canvas has rendered frames."""
    page.wait_for_function(
        "() => window.__viserTestpoints && window.__viserTestpoints.rendererInfo"
        " && window.__viserTestpoints.rendererInfo.render.frame > 5",
        timeout=timeout * 1000,
    )
    deadline = time.monotonic() + timeout
    while not viewer.server.get_clients():  # the page renders before its connection is registered
        if time.monotonic() > deadline:
            raise TimeoutError(f"the page at {viewer.url} did not connect within {timeout} s")
        time.sleep(0.05)


def wait_for_pose(page, handles, timeout: float = 30.0) -> None:
    """Wait until the page has drawn every scene node of ``handles`` (Viser handles) where the server put it.

    The page applies a node's pose in the frame loop (``poseUpdateState`` becomes ``"updated"``); the wait
    ends once that frame has been rendered (the renderer's frame counter moved on).
    """
    nodes = [[h.name, [float(v) for v in h.position]] for h in handles]
    page.wait_for_function(
        """(nodes) => {
            const poses = window.__viserMutable && window.__viserMutable.nodePoseData;
            const info = window.__viserTestpoints && window.__viserTestpoints.rendererInfo;
            if (!poses || !info) return false;
            const placed = nodes.every(([name, p]) => {
                const pose = poses[name];
                return pose && pose.poseUpdateState === 'updated' &&
                    Math.abs(pose.position[0] - p[0]) + Math.abs(pose.position[1] - p[1]) +
                    Math.abs(pose.position[2] - p[2]) < 1e-5;
            });
            if (!placed) { window.__placedAt = undefined; return false; }
            if (window.__placedAt === undefined) window.__placedAt = info.render.frame;
            return info.render.frame > window.__placedAt;
        }""",
        arg=nodes,
        polling="raf",
        timeout=timeout * 1000,
    )
    page.evaluate("() => { window.__placedAt = undefined; }")


def wait_for_plots(page, t: float, timeout: float = 30.0) -> None:
    """Wait until every uPlot chart of the page has its cursor (two equal abscissae) at time ``t`` (s)."""
    page.wait_for_function(
        """(t) => {
            const plots = Object.values((window.__viserTestpoints || {}).uplots || {});
            return plots.length > 0 && plots.every(({chart}) => {
                const x = chart.data[0];
                for (let i = 1; i < x.length; i++) if (x[i] === t && x[i - 1] === t) return true;
                return false;
            });
        }""",
        arg=float(t),
        polling="raf",
        timeout=timeout * 1000,
    )


def dismiss_notifications(page, title: str = "Software WebGL rendering detected") -> None:
    """Close the notifications titled ``title`` (chromium's software-WebGL warning), each one gone before the next."""
    notes = page.locator(".mantine-Notification-root", has_text=title)
    count = """([title, n]) => [...document.querySelectorAll('.mantine-Notification-root')]
        .filter((e) => e.textContent.includes(title)).length < n"""
    for shown in range(notes.count(), 0, -1):
        notes.first.locator("button").first.click()
        page.wait_for_function(count, arg=[title, shown])
