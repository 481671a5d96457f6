"""Fixtures of the page tests: the service under a real uvicorn on tiny models,
and headless Chromium driven by Selenium.

The models are ``tests/service/svc_helpers.py``'s: a tiny never-trained U-Net
as ``flow-8`` (answers are noise, shapes and seeds are real) and the flow
oracle as ``flow-16`` (P = every free cell, so the route is the A* path).
The tests skip, saying why, when Chromium or its driver is not installed;
``.ci/install-browser`` installs both for CI.
"""
from __future__ import annotations

import shutil
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE.parent / "service") not in sys.path:
    sys.path.insert(0, str(HERE.parent / "service"))

import torch  # noqa: E402
import uvicorn  # noqa: E402
from svc_helpers import FlowOracle, settings, tiny_unet, write_model  # noqa: E402

from service import create_app  # noqa: E402

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--window-size=1400,1000")


@pytest.fixture(scope="session")
def ui_store(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ui_store")
    write_model(root, "flow-8", "flow", 8, torch.jit.script(tiny_unet("flow", 1)))
    write_model(root, "flow-16", "flow", 16, torch.jit.script(FlowOracle()))
    return root


@pytest.fixture(scope="session")
def base_url(ui_store):
    """The service on a free 127.0.0.1 port, served from a thread of this process."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    app = create_app(settings(ui_store, max_grid=16))  # the service refuses what the page offers no more of: 16, its largest model
    server = uvicorn.Server(uvicorn.Config(app, lifespan="on", log_level="warning", access_log=False))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "the service did not start"
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(30)


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    """One headless Chromium per test module, on a fresh profile; ``driver.downloads``
    is the folder its downloads go to."""
    if not (shutil.which(CHROMIUM) and shutil.which(CHROMEDRIVER)):
        pytest.skip(f"needs {CHROMIUM} and {CHROMEDRIVER} (apt-get install chromium chromium-driver, "
                    "as .ci/install-browser does)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    downloads = tmp_path_factory.mktemp("downloads")
    options.add_experimental_option("prefs", {"download.default_directory": str(downloads),
                                              "download.prompt_for_download": False})
    drv = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
    drv.downloads = downloads
    try:
        yield drv
    finally:
        drv.quit()
