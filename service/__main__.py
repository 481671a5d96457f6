"""``python -m service``: serve the model store under uvicorn.

On SIGINT/SIGTERM the app is marked draining first (new requests get 503), then
uvicorn stops accepting, waits for in-flight requests and runs the lifespan
shut-down, which lets the batcher finish its rows.
"""
from __future__ import annotations

import logging

import uvicorn

from .app import create_app
from .settings import Settings


class DrainingServer(uvicorn.Server):
    def __init__(self, config: uvicorn.Config, app):
        super().__init__(config)
        self._app = app

    def drain(self) -> None:
        """Refuse new requests (503) from now on; uvicorn then stops accepting."""
        self._app.state.draining = True
        self.should_exit = True

    def handle_exit(self, sig, frame) -> None:
        self._app.state.draining = True
        super().handle_exit(sig, frame)


def main() -> None:
    settings = Settings()
    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    app = create_app(settings)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, access_log=False,
                            log_level=settings.log_level.lower(), timeout_graceful_shutdown=settings.shutdown_timeout_s)
    DrainingServer(config, app).run()


if __name__ == "__main__":
    main()
