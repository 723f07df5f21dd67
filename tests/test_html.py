"""``catapult launch --html``: one self-contained interactive animation of a launch (plotly).

The frames are checked against the launch itself (rest, hold, release states, separation, the
flight to the landing point). The file is then loaded in headless Chromium (Debian's
``chromium``), which must draw both 3-D scenes with WebGL and step the animation to the
landing; that test is skipped, saying so, where no Chromium is installed.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from builders import COARSE

from catapult_cli.html import launch_frames
from catapult_cli.main import main
from physics.scenes.ycatapult import PRESETS, YCatapult

ARGV = ["launch", "--scene", "y", "--preset", "realistic", "--pull", "0.2", "--angle", "40"]
ARGV += [arg for k, v in COARSE.items() for arg in ("--set", f"{k}={v}")]
BROWSERS = ("chromium", "chromium-browser", "google-chrome")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)
# Run in the page once it has loaded: wait for the plot and its frames, step the animation to
# its last frame and report the plot's 3-D scenes, WebGL canvases and the bird's position.
PROBE = """(async () => {
  const until = async (ready) => {
    for (let i = 0; i < 600; i++) {
      const value = ready();
      if (value) return value;
      await new Promise((resolve) => setTimeout(resolve, 100));
    }
    throw new Error('the plot did not appear');
  };
  const gd = await until(() => {
    const g = document.getElementById('launch');
    return g && g._transitionData && g._transitionData._frames.length ? g : null;
  });
  const frames = gd._transitionData._frames;
  await Plotly.animate(gd, [frames[frames.length - 1].name],
    {frame: {duration: 0, redraw: true}, transition: {duration: 0}, mode: 'immediate'});
  const bird = gd._fullData.filter((t) => t.name === 'bird')[1];
  return {frames: frames.length, scenes: gd._fullLayout._subplots.gl3d.length,
          canvases: document.querySelectorAll('canvas').length,
          bird: [bird.x[0], bird.y[0], bird.z[0]],
          webgl_missing: document.body.innerText.includes('WebGL is not supported')};
})()"""


class DevTools:
    """Chromium driven over ``--remote-debugging-pipe`` (DevTools protocol messages, each
    JSON ended by a NUL byte, read on fd 3 and written on fd 4): no driver to install."""

    def __init__(self, browser: str, profile: Path) -> None:
        to_browser, self._writer = os.pipe()
        self._reader, from_browser = os.pipe()

        def wire() -> None:  # in the child: the protocol's fds 3 and 4
            os.dup2(to_browser, 3)
            os.dup2(from_browser, 4)

        command = [browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}"]
        command += ["--remote-debugging-pipe", "about:blank"]
        self.process = subprocess.Popen(
            command,
            preexec_fn=wire,
            pass_fds=(3, 4),  # kept open after wire() made them the pipes
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_browser)
        os.close(from_browser)
        self._buffer, self._next, self.events = b"", 0, []

    def call(self, method: str, session: str | None = None, **params) -> dict:
        """Send a command and wait for its answer (events on the way are kept)."""
        self._next += 1
        message = {"id": self._next, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._writer, json.dumps(message).encode() + b"\0")
        while True:
            answer = self._receive()
            if answer.get("id") == self._next:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer["result"]
            self.events.append(answer)

    def wait_for(self, method: str) -> dict:
        while True:
            event = self._receive()
            if event.get("method") == method:
                return event
            self.events.append(event)

    def _receive(self) -> dict:
        while b"\0" not in self._buffer:
            chunk = os.read(self._reader, 1 << 16)
            if not chunk:
                raise RuntimeError("the browser closed the pipe")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def close(self) -> None:
        self.process.kill()
        self.process.wait(timeout=30)
        os.close(self._reader)
        os.close(self._writer)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    path = tmp_path_factory.mktemp("html") / "launch.html"
    assert main([*ARGV, "--target", "9,0.5", "--html", str(path)]) == 0
    return path


def test_the_animation_runs_from_rest_to_the_landing():
    params = PRESETS["realistic"].with_values(**COARSE)
    launch = YCatapult(params).simulate(0.2, np.radians(40.0))
    frames = launch_frames(launch, launch.rig.pouch)
    labels = [f.label for f in frames]
    assert labels[:2] == ["at rest", "held"] and labels[-1] == "landed"
    assert any(label.startswith("release, ") for label in labels)
    assert sum(label.startswith("separation") for label in labels) == 1
    rest = launch.model.positions(launch.model.rest_state())
    np.testing.assert_array_equal(frames[0].positions, rest)
    np.testing.assert_array_equal(frames[1].positions, launch.model.positions(launch.hold))
    np.testing.assert_allclose(frames[-1].bird, launch.result.landing_point, atol=1e-12)
    assert frames[-1].flight_samples == len(launch.result.trajectory)


def test_the_file_is_self_contained(page):
    text = page.read_text()
    assert not re.search(r"<script[^>]+src=", text)  # plotly.js is inside, not fetched
    assert "Plotly.newPlot" in text and '"name":"target"' in text


def test_headless_chromium_draws_and_animates_the_launch(page, tmp_path):
    browser = next((b for b in map(shutil.which, BROWSERS) if b), None)
    if browser is None:
        pytest.skip("no Chromium installed (apt-get install chromium) to load the page in")
    chrome = DevTools(browser, tmp_path / "profile")
    try:
        target = next(
            t["targetId"]
            for t in chrome.call("Target.getTargets")["targetInfos"]
            if t["type"] == "page"
        )
        session = chrome.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        chrome.call("Runtime.enable", session)
        chrome.call("Page.enable", session)
        chrome.call("Page.navigate", session, url=page.as_uri())
        chrome.wait_for("Page.loadEventFired")
        answer = chrome.call(
            "Runtime.evaluate", session, expression=PROBE, awaitPromise=True, returnByValue=True
        )
    finally:
        chrome.close()
    assert "exceptionDetails" not in answer, answer
    thrown = [e for e in chrome.events if e.get("method") == "Runtime.exceptionThrown"]
    assert not thrown, thrown
    state = answer["result"]["value"]
    assert not state["webgl_missing"]
    assert state["scenes"] == 2 and state["canvases"] >= 2
    result = YCatapult(PRESETS["realistic"].with_values(**COARSE)).launch(0.2, np.radians(40.0))
    np.testing.assert_allclose(state["bird"], result.landing_point, atol=1e-9)
    assert state["frames"] > 10
