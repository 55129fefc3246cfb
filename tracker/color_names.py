"""The Color Names (CNnorm) lookup table: locating, loading and fetching it.

The table is third-party data and is never committed. It is found, in order,
at an explicit path, at ``$UAVTRACK_CN_TABLE``, or in the user cache that
``uavtrack assets fetch`` fills; :func:`auto_cn_table` also fills the cache
when none is configured and this machine is online.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path
from typing import Callable

import numpy as np

from .download import fetch_bytes
from .errors import AssetError

CN_TABLE_ENV = "UAVTRACK_CN_TABLE"
CN_TABLE_SHAPE = (32768, 10)
CN_TABLE_URL = (
    "https://github.com/martin-danelljan/ECO/raw/master/feature_extraction/lookup_tables/CNnorm.mat"
)
# SHA-256 of the table as little-endian float32, C order, shape (32768, 10).
CN_TABLE_SHA256 = "b40dfd1fbad9fc9df474d9854f75d4f18984446a719c5d224c8a90105f405142"
FETCH_COMMAND = "uavtrack assets fetch cn"
# The most CNnorm.mat can be: the table as uncompressed float64 plus room for the MAT headers, bytes.
CN_MAT_MAX_BYTES = CN_TABLE_SHAPE[0] * CN_TABLE_SHAPE[1] * 8 + 65536
# CNnorm's rows are the 11 colour-name probabilities of each RGB bin, centred and projected onto the 10-D
# subspace orthogonal to (1, ..., 1) (an orthonormal basis), so |row|^2 = |p|^2 - 1/11, in [0, 10/11].
CN_ROW_NORM_MAX = (10 / 11) ** 0.5
CN_COLUMN_STD_MIN = 0.01  # each of the 10 features varies across the bins (0.063 the least in CNnorm)


def cache_root() -> Path:
    """The user cache of downloaded assets: ``$XDG_CACHE_HOME/uavtrack`` or ``~/.cache/uavtrack``."""
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "uavtrack"


def cache_path() -> Path:
    """Where ``uavtrack assets fetch`` stores the table."""
    return cache_root() / "cn_table.npy"


def table_digest(table: np.ndarray) -> str:
    """SHA-256 of a table's float32 little-endian bytes."""
    return hashlib.sha256(np.ascontiguousarray(table, dtype="<f4").tobytes()).hexdigest()


def locate_asset(explicit: str | os.PathLike | None, env_var: str, cached: Path,
                 cached_ok: Callable[[Path], bool]) -> Path | None:
    """Where a downloadable asset is: ``explicit``, else ``$env_var``, else ``cached`` if ``cached_ok(cached)``.

    Returns None when none of them applies; an explicit or environment path is
    returned as given (its loader reports it when it is missing or wrong).
    """
    if explicit is not None:
        return Path(explicit)
    env = os.environ.get(env_var)
    if env:
        return Path(env)
    return cached if cached_ok(cached) else None


def find_cn_table(path: str | os.PathLike | None = None) -> Path | None:
    """Resolve the table's location, or None when none is configured or cached."""
    return locate_asset(path, CN_TABLE_ENV, cache_path(), Path.exists)


def check_cn_table(table: np.ndarray, source: str) -> np.ndarray:
    """Check a table's content, not only its shape: finite, each row a projected distribution, not degenerate.

    Parameters
    ----------
    table : ndarray, shape (32768, 10)
    source : str
        Where it came from, for the message.

    Returns
    -------
    ndarray, shape (32768, 10), float32, C-contiguous

    Raises
    ------
    AssetError
        NaN or infinite values, a row longer than a centred 11-name distribution can be, or a feature
        that does not vary (an all-zero or constant table).
    """
    table = np.asarray(table)
    if table.shape != CN_TABLE_SHAPE or not np.issubdtype(table.dtype, np.floating):
        raise AssetError(f"Color Names table {source} has shape {table.shape} and dtype {table.dtype}, "
                         f"expected {CN_TABLE_SHAPE} float")
    table = np.ascontiguousarray(table, dtype=np.float32)
    bad = ~np.isfinite(table).all(axis=1)
    if bad.any():
        raise AssetError(f"Color Names table {source} holds NaN or infinite values ({int(bad.sum())} of "
                         f"{table.shape[0]} rows, the first at row {int(np.argmax(bad))}); {_REFETCH}")
    norms = np.sqrt(np.einsum("ij,ij->i", table, table, dtype=np.float64))
    if norms.max() > CN_ROW_NORM_MAX * (1 + 1e-4):
        row = int(np.argmax(norms))
        raise AssetError(f"Color Names table {source}: row {row} has length {norms[row]:.4g}, more than the "
                         f"{CN_ROW_NORM_MAX:.4g} of a centred 11-name distribution (not a CNnorm table); {_REFETCH}")
    spread = table.std(axis=0, dtype=np.float64)
    if spread.min() < CN_COLUMN_STD_MIN:
        raise AssetError(f"Color Names table {source}: feature {int(np.argmin(spread))} does not vary across the "
                         f"colours (standard deviation {spread.min():.3g}; all-zero or constant table); {_REFETCH}")
    return table


_REFETCH = f"replace it with '{FETCH_COMMAND}'"


def load_cn_table(path: str | os.PathLike) -> np.ndarray:
    """Load and check a CNnorm table.

    Parameters
    ----------
    path : path-like
        A ``.npy`` file holding a (32768, 10) array.

    Returns
    -------
    ndarray, shape (32768, 10), float32, C-contiguous
    """
    p = Path(path)
    if not p.is_file():
        raise AssetError(f"Color Names table not found: {p} (fetch it with '{FETCH_COMMAND}', or set {CN_TABLE_ENV} "
                         "to a CNnorm .npy file)")
    try:
        table = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise AssetError(f"Color Names table {p} is not a readable .npy file: {exc}") from None
    return check_cn_table(table, str(p))


def table_from_mat(data: bytes) -> np.ndarray:
    """Extract the (32768, 10) float32 table from the bytes of ``CNnorm.mat``."""
    from scipy.io import loadmat

    try:
        mat = loadmat(io.BytesIO(data))
    except Exception as exc:  # scipy raises several unrelated types for bad files
        raise AssetError(f"downloaded file is not a MATLAB .mat file: {exc}") from None
    arrays = [v for k, v in mat.items() if not k.startswith("__") and getattr(v, "shape", None) == CN_TABLE_SHAPE]
    if not arrays:
        raise AssetError(f"downloaded .mat holds no {CN_TABLE_SHAPE} array")
    return np.ascontiguousarray(arrays[0], dtype=np.float32)


def fetch_cn_table(dest: str | os.PathLike | None = None, url: str = CN_TABLE_URL,
                   expected_sha256: str = CN_TABLE_SHA256, timeout_s: float = 60.0) -> Path:
    """Download CNnorm, verify its digest and store it as ``.npy``.

    Parameters
    ----------
    dest : path-like, optional
        Destination file (an existing folder receives ``cn_table.npy``); defaults to :func:`cache_path`.
    url : str
        Source of ``CNnorm.mat`` (``file://`` URLs work too).
    expected_sha256 : str
        Digest of the converted float32 table; a mismatch stores nothing.
    timeout_s : float
        Network timeout in seconds.

    Returns
    -------
    Path
        Where the verified table was written.
    """
    target = Path(dest) if dest is not None else cache_path()
    if target.is_dir():
        target = target / cache_path().name
    data = fetch_bytes(url, CN_MAT_MAX_BYTES, "the Color Names table", timeout_s=timeout_s)
    table = table_from_mat(data)
    digest = table_digest(table)
    if digest != expected_sha256:
        raise AssetError(f"Color Names table from {url} has SHA-256 {digest}, expected {expected_sha256}; nothing stored")
    check_cn_table(table, url)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp.npy")  # per process: sweep workers may fetch at once
    try:
        np.save(tmp, table)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)  # a failed write or rename leaves no partial file behind
    return target


# Outcome of this process's one automatic download attempt (None: not tried yet).
_AUTO_FETCH_ERROR: list[str] = []


def auto_cn_table(timeout_s: float = 20.0) -> tuple[np.ndarray | None, str | None]:
    """The table from ``$UAVTRACK_CN_TABLE`` or the cache, else downloaded into the cache.

    A configured path that does not hold a valid table is an error (a typo
    must not silently drop a feature). When nothing is configured or cached,
    one download is tried per process; if it fails the reason is returned
    and the caller runs without Color Names.

    Returns
    -------
    table : ndarray, shape (32768, 10), float32, or None
    reason : str or None
        Why there is no table (None when there is one).
    """
    path = find_cn_table()
    if path is not None:
        return load_cn_table(path), None
    if _AUTO_FETCH_ERROR:
        return None, _AUTO_FETCH_ERROR[0]
    try:
        return load_cn_table(fetch_cn_table(url=CN_TABLE_URL, timeout_s=timeout_s)), None
    except AssetError as exc:
        _AUTO_FETCH_ERROR.append(f"not found ({CN_TABLE_ENV} is unset and {cache_path()} does not exist) and not "
                                 f"downloadable ({exc})")
        return None, _AUTO_FETCH_ERROR[0]
