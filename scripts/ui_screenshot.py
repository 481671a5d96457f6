"""docs/ui.png: the page (service/static) with a finished 48x48 plan, in headless Chromium.

    GENPLANNER_THREADS=2 python -m service &        # the committed model store on 127.0.0.1:8000
    python scripts/ui_screenshot.py [--url http://127.0.0.1:8000] [--out docs/ui.png]

The maze is ``GET /mazes/random?family=random&height=48&width=48&seed=9``,
uploaded to the page as a PNG, then planned by flow-48, best of 4, seed 7; the
picture is taken once the x̂₀ animation has played, scrubbed back to its first step.  Needs
/usr/bin/chromium and /usr/bin/chromedriver (``.ci/install-browser``).
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import httpx
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support.ui import Select, WebDriverWait

from genplanner import codec

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1400,1020", "--hide-scrollbars")
MAZE = dict(family="random", height=48, width=48, seed=9)
OPTIONS = dict(model="flow-48", samples="4", seed="7")
STEP = 0  # the x̂₀ step shown, 0-based


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="http://127.0.0.1:8000")
    ap.add_argument("--out", type=Path, default=Path("docs/ui.png"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        maze = codec.parse_walls(httpx.get(f"{args.url}/mazes/random", params=MAZE).raise_for_status().json()["maze"])
        png = Path(tmp) / "maze-48.png"
        png.write_bytes(codec.encode_png(maze, cell_px=4))
        options = webdriver.ChromeOptions()
        options.binary_location = "/usr/bin/chromium"
        for flag in (*FLAGS, f"--user-data-dir={tmp}/profile"):
            options.add_argument(flag)
        driver = webdriver.Chrome(options=options, service=Service("/usr/bin/chromedriver"))
        try:
            shoot(driver, args.url, png, args.out)
        finally:
            driver.quit()


def shoot(driver, url: str, png: Path, out: Path) -> None:
    wait = WebDriverWait(driver, 120, poll_frequency=0.1)
    driver.get(f"{url}/")
    wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, "#families button"))
    Select(driver.find_element(By.ID, "model")).select_by_value(OPTIONS["model"])
    for name in ("samples", "seed"):
        field = driver.find_element(By.ID, name)
        field.clear()
        field.send_keys(OPTIONS[name])
    driver.find_element(By.ID, "upload").send_keys(str(png))
    wait.until(lambda d: d.find_element(By.ID, "status").text.startswith("Planned"))
    wait.until(lambda d: d.find_element(By.ID, "play").text == "Play")  # the animation has played
    slider = driver.find_element(By.ID, "frame")  # back to an early step: the plan emerging from noise
    slider.send_keys(Keys.HOME, *[Keys.ARROW_RIGHT] * STEP)
    driver.execute_script("document.activeElement.blur()")
    out.parent.mkdir(parents=True, exist_ok=True)
    driver.save_screenshot(str(out))
    print(f"wrote {out} ({out.stat().st_size // 1024} KB)")


if __name__ == "__main__":
    main()
