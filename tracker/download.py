"""Bounded downloads of the third-party assets: a checked URL, a size cap, one error type."""

from __future__ import annotations

import http.client
import urllib.parse
import urllib.request
from collections.abc import Callable

from .errors import AssetError

URL_SCHEMES = ("http", "https", "file")
_CHUNK = 1 << 16  # bytes read at a time


def check_url(url: str, what: str) -> None:
    """Refuse a URL that urllib could not fetch, before any download starts.

    Raises
    ------
    AssetError
        ``url`` does not parse (``http://[::1``) or has no ``http``, ``https`` or ``file`` scheme (``notaurl``).
    """
    try:
        parts = urllib.parse.urlsplit(url)
        parts.port  # noqa: B018 - parses the port, which raises on "http://host:x"
    except ValueError as exc:
        raise AssetError(f"{what}: {url!r} is not a URL ({exc})") from None
    if parts.scheme not in URL_SCHEMES or (parts.scheme != "file" and not parts.netloc):
        raise AssetError(f"{what}: {url!r} is not a URL (expected http://, https:// or file://)")


def fetch_bytes(url: str, max_bytes: int, what: str, timeout_s: float = 60.0,
                opener: Callable | None = None) -> bytes:
    """The bytes at ``url``, refusing more than ``max_bytes``.

    Parameters
    ----------
    url : str
        ``http``, ``https`` or ``file`` URL.
    max_bytes : int
        The most the asset can be; reading stops one byte past it (``file:///dev/zero`` ends there).
    what : str
        What is downloaded, for the error message.
    timeout_s : float
        Network timeout, s.
    opener : callable(url, timeout=...) -> response, optional
        ``urllib.request.urlopen`` unless a test injects another.

    Raises
    ------
    AssetError
        A bad URL, a failed transfer, or more than ``max_bytes`` bytes; one line naming the URL.
    """
    check_url(url, what)
    opener = urllib.request.urlopen if opener is None else opener
    try:
        with opener(url, timeout=timeout_s) as response:
            declared = response.headers.get("Content-Length") if getattr(response, "headers", None) else None
            if declared is not None and declared.isdigit() and int(declared) > max_bytes:
                raise AssetError(f"cannot download {what} from {url}: it is {int(declared)} bytes, more than the "
                                 f"{max_bytes} it can be; nothing stored")
            data = bytearray()
            while len(data) <= max_bytes:
                chunk = response.read(min(_CHUNK, max_bytes + 1 - len(data)))
                if not chunk:
                    break
                data += chunk
    except (OSError, ValueError, http.client.HTTPException) as exc:
        raise AssetError(f"cannot download {what} from {url}: {exc}") from None
    if len(data) > max_bytes:
        raise AssetError(f"cannot download {what} from {url}: more than the {max_bytes} bytes it can be; "
                         "nothing stored")
    return bytes(data)
