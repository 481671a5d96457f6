"""The page's files as the service serves them (the browser test is tests/ui):
/ leads to /ui/, every file the page loads is served, and none names another host."""
from __future__ import annotations

import re

import pytest
from svc_helpers import running

from service.page import STATIC

pytestmark = pytest.mark.anyio


async def test_root_redirects_to_the_page_and_its_files_are_served(store):
    async with running(store) as (app, client):
        root = await client.get("/")
        page = await client.get("/ui/")
        assert root.status_code == 307 and root.headers["location"] == "ui/"
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        html = page.text
        linked = re.findall(r'(?:src|href)="([\w.]+)"', html)
        imported = {m for js in STATIC.glob("*.js") for m in re.findall(r'from "\./([\w.]+)"', js.read_text())}
        assert {"app.js", "style.css"} <= set(linked) and imported
        for name in {*linked, *imported}:
            r = await client.get(f"/ui/{name}")
            assert r.status_code == 200, name
            kind = "javascript" if name.endswith(".js") else "css"
            assert kind in r.headers["content-type"], (name, r.headers["content-type"])
        missing = await client.get("/ui/nothing.js")
    assert missing.status_code == 404 and missing.json()["error"]["status"] == 404


def test_the_page_names_no_other_host():
    """It must work offline: no CDN, no font or script from elsewhere."""
    for path in STATIC.iterdir():
        assert not re.search(r"(https?:)?//[\w-]+\.[\w.-]+", path.read_text()), path.name
