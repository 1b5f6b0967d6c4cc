"""A headless Chromium driven over its DevTools protocol, for the report's browser test.

Chromium started with ``--remote-debugging-pipe`` reads protocol messages (JSON, each ended
by a NUL byte) from its file descriptor 3 and writes its answers and events to descriptor 4,
so no WebDriver, web socket or network port is needed.
"""

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time

#: Flags that work as root in a closed network, with nothing started in the background.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio")


def find_chromium():
    """The path of a Chromium (or Chrome) executable, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium with one page; ``with Browser() as b: b.open(url)``.

    Attributes
    ----------
    console : list of dict
        Console messages, uncaught exceptions and browser log entries of the page:
        ``{"level": ..., "text": ...}``.
    """

    def __init__(self, executable=None, width=1280, height=1000, timeout=60.0):
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise RuntimeError("no Chromium found")
        self.width, self.height, self.timeout = width, height, timeout
        self.console = []
        self._id = 0
        self._buffer = b""
        self._events = []

    # -- the pipe -------------------------------------------------------------------------
    def __enter__(self):
        self._profile = tempfile.mkdtemp(prefix="mesoloop-chromium-")
        import fcntl

        def high(fd):
            # above 4, so that putting one end on 3 cannot overwrite the other
            moved = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
            os.close(fd)
            return moved

        to_browser_r, self._to_browser = (high(fd) for fd in os.pipe())
        self._from_browser, from_browser_w = (high(fd) for fd in os.pipe())
        args = [self.executable, *FLAGS, f"--user-data-dir={self._profile}",
                f"--window-size={self.width},{self.height}", "--remote-debugging-pipe",
                "about:blank"]

        # the browser reads descriptor 3 and writes descriptor 4: bash (which, unlike a
        # POSIX sh, takes descriptors above 9) puts the pipe's ends there and closes their
        # first numbers just before it becomes the browser
        r, w = to_browser_r, from_browser_w
        line = f'exec "$0" "$@" 3<&{r} 4>&{w} {r}<&- {w}>&-'
        bash = shutil.which("bash") or "/bin/bash"
        self._proc = subprocess.Popen([bash, "-c", line, *args], pass_fds=(r, w),
                                      stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL)
        os.close(to_browser_r)
        os.close(from_browser_w)
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self._session = self.call("Target.attachToTarget", {"targetId": target,
                                                            "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable", session=True)
        self.call("Emulation.setDeviceMetricsOverride", {
            "width": self.width, "height": self.height, "deviceScaleFactor": 1,
            "mobile": False}, session=True)
        return self

    def __exit__(self, *exc):
        try:
            self.call("Browser.close")
        except (RuntimeError, OSError):
            pass
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        for fd in (self._to_browser, self._from_browser):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self._profile, ignore_errors=True)
        return False

    def _read_message(self, deadline):
        import select

        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError("Chromium did not answer in time")
            ready, _, _ = select.select([self._from_browser], [], [], left)
            if ready:
                chunk = os.read(self._from_browser, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed its pipe")
                self._buffer += chunk
        raw, _, self._buffer = self._buffer.partition(b"\0")
        return json.loads(raw)

    def _note(self, message):
        """Keep what the page said on its console; keep every event for waits."""
        method, params = message.get("method"), message.get("params", {})
        if method == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", "")))
                            for a in params.get("args", []))
            self.console.append({"level": params.get("type"), "text": text})
        elif method == "Runtime.exceptionThrown":
            d = params.get("exceptionDetails", {})
            self.console.append({"level": "error", "text": d.get("text", "") + " " +
                                 str(d.get("exception", {}).get("description", ""))})
        elif method == "Log.entryAdded":
            e = params.get("entry", {})
            self.console.append({"level": e.get("level"), "text": e.get("text", "")})
        self._events.append(message)

    def call(self, method, params=None, session=False, timeout=None):
        """Send one command and return its result (events that come first are kept)."""
        self._id += 1
        message = {"id": self._id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = self._session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            answer = self._read_message(deadline)
            if answer.get("id") == self._id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer.get("result", {})
            self._note(answer)

    def wait_for(self, method, timeout=None):
        """Wait for the page's event ``method`` (one already seen counts)."""
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            for k, e in enumerate(self._events):
                if e.get("method") == method:
                    del self._events[k]
                    return e.get("params", {})
            self._note(self._read_message(deadline))

    # -- what the test does ---------------------------------------------------------------
    def open(self, url):
        """Load ``url`` and wait for its load event."""
        self._events.clear()
        self.call("Page.navigate", {"url": url}, session=True)
        self.wait_for("Page.loadEventFired")

    def evaluate(self, expression):
        """The value of a JavaScript expression (awaited when it is a promise)."""
        result = self.call("Runtime.evaluate", {"expression": expression,
                                                "returnByValue": True, "awaitPromise": True},
                           session=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression!r}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def screenshot(self, path, full_page=True, clip_height=None):
        """Save a PNG of the page (all of it, or its top ``clip_height`` pixels)."""
        params = {"format": "png"}
        if full_page or clip_height:
            size = self.call("Page.getLayoutMetrics", session=True)["cssContentSize"]
            height = size["height"] if clip_height is None else min(clip_height,
                                                                    size["height"])
            params.update(captureBeyondViewport=True, clip={
                "x": 0, "y": 0, "width": size["width"], "height": height, "scale": 1})
        data = self.call("Page.captureScreenshot", params, session=True, timeout=120)["data"]
        with open(path, "wb") as fh:
            fh.write(base64.b64decode(data))
        return path

    def print_pdf(self, path):
        """Print the page to PDF (A4, the page's print style sheet) and save it."""
        data = self.call("Page.printToPDF", {"printBackground": True, "preferCSSPageSize":
                                             True}, session=True, timeout=180)["data"]
        with open(path, "wb") as fh:
            fh.write(base64.b64decode(data))
        return path


def embedded_images(browser):
    """The ``alt`` names of the open page's images, each checked decoded and embedded in the
    page as a PNG ``data:`` URL."""
    images = browser.evaluate(
        "Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, "
        "i.src.slice(0, 21)])")
    for alt, complete, width, src in images:
        assert complete and width > 0, f"{alt} did not decode"
        assert src == "data:image/png;base64", f"{alt} is not embedded"
    return [alt for alt, *_ in images]


def downloads(browser):
    """``[name, header line, number of lines]`` of every ``a[download]`` of the open page,
    each fetched from the page itself."""
    return browser.evaluate(
        "Promise.all(Array.from(document.querySelectorAll('a[download]')).map(a => "
        "fetch(a.href).then(r => r.text()).then(t => [a.download, t.split('\\n')[0], "
        "t.trim().split('\\n').length])))")


def assert_whole_page(browser):
    """Nothing outside the open page was asked for, and its console holds no error."""
    outside = browser.evaluate(
        "performance.getEntriesByType('resource').map(e => e.name)"
        ".filter(n => !n.startsWith('data:'))")
    assert outside == []
    errors = [m for m in browser.console if m["level"] in ("error", "assert")]
    assert errors == [], errors
