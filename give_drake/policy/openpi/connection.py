"""The client end of openpi's websocket protocol, with timeouts and reconnection.

``PolicyConnection(config).infer(observation)`` sends one msgpack observation and
returns the decoded reply dict.  Every wait is bounded:

* connecting: ``connect_timeout_s`` for TCP + websocket handshake + the metadata
  frame the server sends first;
* a reply: ``reply_timeout_s``; a late reply would arrive out of step with the
  next request, so a timeout closes the connection and fails (no retry: a server
  slower than the policy period cannot drive the robot);
* a lost connection (server down, restarted, closed after an error): up to
  ``reconnect_attempts`` new connections, waiting ``b, 2b, 4b, ...`` seconds
  (``b = reconnect_backoff_s``) before each, then fail.

A text frame is a server-side error (openpi sends the traceback as a string and
closes); it fails at once with the traceback's last line.  Failures raise
``PolicyServerError`` with a one-line reason.  The API key is read from the
environment variable named by ``api_key_env`` and sent as
``Authorization: Api-Key <key>``; it is never logged or put in a message.
"""

from __future__ import annotations

import inspect
import logging
import os
import time

from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidURI
from websockets.sync.client import connect

from give_drake.policy.openpi import codec
from give_drake.policy.openpi.config import OpenpiConfig

LOG = logging.getLogger(__name__)
REASON_CHARS = 200
# websockets >= 17 wants ``legacy=True`` for a connection that outlives a ``with`` block.
_DIRECT = {"legacy": True} if "legacy" in inspect.signature(connect).parameters else {}
# websockets logs every handshake header (the API key too) at DEBUG: its logger for our
# connections never goes below INFO, whatever the root logger's level.
WEBSOCKET_LOG = logging.getLogger("give_drake.policy.openpi.websocket")
WEBSOCKET_LOG.setLevel(logging.INFO)


class PolicyServerError(RuntimeError):
    """The policy server could not give a usable reply (one-line reason)."""


def one_line(text: str) -> str:
    """Last non-empty line of ``text`` (a traceback's exception), shortened."""
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    line = lines[-1] if lines else "(empty message)"
    return line if len(line) <= REASON_CHARS else line[:REASON_CHARS - 3] + "..."


def api_key_headers(config: OpenpiConfig) -> dict | None:
    """``Authorization`` header from the environment variable ``config.api_key_env``."""
    if not config.api_key_env:
        return None
    key = os.environ.get(config.api_key_env)
    if not key:
        raise PolicyServerError(f"policy.openpi.api_key_env: environment variable "
                                f"{config.api_key_env} is not set")
    return {"Authorization": f"Api-Key {key}"}


class PolicyConnection:
    def __init__(self, config: OpenpiConfig):
        self.config = config
        self.uri = f"ws://{config.host}:{config.port}"
        self.metadata: dict | None = None
        self._ws = None
        self._packer = codec.Packer()

    @property
    def connected(self) -> bool:
        return self._ws is not None

    def connect(self) -> dict:
        """Open the websocket and read the server's metadata (bounded by connect_timeout_s)."""
        self.close()
        timeout = self.config.connect_timeout_s
        try:
            ws = connect(self.uri, open_timeout=timeout, close_timeout=timeout,
                         compression=None, max_size=None, proxy=None,
                         additional_headers=api_key_headers(self.config), logger=WEBSOCKET_LOG,
                         **_DIRECT)
        except (OSError, TimeoutError, InvalidHandshake, InvalidURI) as e:
            raise PolicyServerError(f"cannot connect to the policy server at {self.uri}: "
                                    f"{one_line(e) or type(e).__name__}") from None
        try:
            first = ws.recv(timeout=timeout)
        except (TimeoutError, ConnectionClosed) as e:
            ws.close()
            raise PolicyServerError(f"policy server at {self.uri} sent no metadata within "
                                    f"{timeout} s ({type(e).__name__})") from None
        if isinstance(first, str):
            ws.close()
            raise PolicyServerError(f"policy server at {self.uri} refused the connection: "
                                    f"{one_line(first)}")
        metadata = codec.unpackb(first)
        if not isinstance(metadata, dict):
            ws.close()
            raise PolicyServerError(f"policy server at {self.uri} sent metadata that is a "
                                    f"{type(metadata).__name__}, not a dict")
        self._ws, self.metadata = ws, metadata
        LOG.info("connected to policy server %s (metadata keys: %s)", self.uri, sorted(metadata))
        return metadata

    def reconnect(self) -> dict:
        """Connect again with exponential backoff; the last failure when all attempts fail."""
        wait = self.config.reconnect_backoff_s
        error = PolicyServerError(f"no connection to {self.uri}")
        for _ in range(max(self.config.reconnect_attempts, 0)):
            time.sleep(wait)
            wait *= 2.0
            try:
                return self.connect()
            except PolicyServerError as e:
                error = e
        raise error

    def infer(self, observation: dict) -> dict:
        """One request; reconnects (with backoff) when the connection was lost."""
        data = self._packer.pack(observation)
        if self._ws is None:
            self.connect_with_retries()
        try:
            return self._round_trip(data)
        except ConnectionClosed:
            self.close()
        LOG.warning("policy server %s closed the connection; reconnecting", self.uri)
        try:
            self.reconnect()
        except PolicyServerError as e:
            raise PolicyServerError(f"policy server at {self.uri} closed the connection and "
                                    f"reconnecting failed: {e}") from None
        try:
            return self._round_trip(data)
        except ConnectionClosed:
            self.close()
            raise PolicyServerError(f"policy server at {self.uri} closed the connection "
                                    "again after reconnecting") from None

    def connect_with_retries(self) -> None:
        """Connect; when that fails, ``reconnect`` (with backoff) if any attempts are allowed."""
        try:
            self.connect()
        except PolicyServerError:
            if self.config.reconnect_attempts <= 0:
                raise
            self.reconnect()

    def _round_trip(self, data: bytes) -> dict:
        self._ws.send(data)
        try:
            reply = self._ws.recv(timeout=self.config.reply_timeout_s)
        except TimeoutError:
            self.close()
            raise PolicyServerError(f"policy server at {self.uri} did not reply within "
                                    f"{self.config.reply_timeout_s} s") from None
        if isinstance(reply, str):
            self.close()
            raise PolicyServerError(f"policy server error: {one_line(reply)}")
        try:
            message = codec.unpackb(reply)
        except codec.CodecError as e:
            raise PolicyServerError(f"policy server reply cannot be decoded: {e}") from None
        return message

    def close(self) -> None:
        ws, self._ws = self._ws, None
        if ws is not None:
            try:
                ws.close()
            except Exception:             # closing a broken socket: nothing left to do
                pass
