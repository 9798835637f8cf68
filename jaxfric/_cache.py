"""JAX's persistent compilation cache, switched on in the user's cache folder.

A fresh Python process recompiles every jaxfric kernel; with the cache on, the compiled
executables are read back from disk instead. [`enable_compilation_cache`][jaxfric.enable_compilation_cache]
is what the `jaxfric` command calls at start-up and what library users call once, before their
first jaxfric call.

Several processes may share the folder. JAX's own file cache (``jax._src.lru_cache.LRUCache``,
jax 0.4.30 - 0.10) writes an entry with a plain ``write_bytes`` and, unless a size limit and the
optional ``filelock`` package are set up, without a lock: a second process can read a half-written
entry (JAX then warns and recompiles), and a process killed while writing leaves a truncated entry
that is never rewritten. jaxfric therefore installs a file cache that writes each entry to a
private temporary file in the same folder and renames it into place (``os.replace``, atomic on
POSIX and Windows), so a reader sees either no entry or a complete one. Where JAX's internals do
not have the expected shape the plain JAX cache is used.
"""

import os
import pathlib
import tempfile

import jax


__all__ = ["enable_compilation_cache", "default_cache_dir", "NO_CACHE_ENV", "CACHE_DIR_ENV"]

#: Environment variable that turns the cache off (``1``, ``true``, ``yes`` or ``on``).
NO_CACHE_ENV = "JAXFRIC_NO_CACHE"
#: Environment variable that sets the cache folder (used as is, no version sub-folder added).
CACHE_DIR_ENV = "JAXFRIC_CACHE_DIR"

_TRUE = ("1", "true", "yes", "on")
# The name JAX's file cache gives an entry: ``<key>-cache``.
_ENTRY_SUFFIX = "-cache"


def _cache_disabled_by_env() -> bool:
    return os.environ.get(NO_CACHE_ENV, "").strip().lower() in _TRUE


def default_cache_dir() -> pathlib.Path:
    """The folder [`enable_compilation_cache`][jaxfric.enable_compilation_cache] uses without a path.

    ``$JAXFRIC_CACHE_DIR`` if set; otherwise ``$XDG_CACHE_HOME/jaxfric/jax-<jax version>``,
    with ``XDG_CACHE_HOME`` defaulting to ``~/.cache``. The JAX version is part of the folder
    name so that entries of an old JAX can be removed by deleting one folder (JAX's cache keys
    contain the version as well, so a stale entry is never used).
    """
    explicit = os.environ.get(CACHE_DIR_ENV, "").strip()
    if explicit:
        return pathlib.Path(explicit).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    root = pathlib.Path(base).expanduser() if base else pathlib.Path.home() / ".cache"
    return root / "jaxfric" / f"jax-{jax.__version__}"


def _atomic_cache_class():
    """A subclass of JAX's file cache whose ``put`` is atomic, or None if JAX's layout differs."""
    try:
        from jax._src.lru_cache import LRUCache
    except ImportError:  # JAX's internals moved: fall back to the plain JAX cache
        return None

    class _AtomicFileCache(LRUCache):
        """JAX's file cache with entries written to a temporary file and renamed into place."""

        def put(self, key: str, value: bytes) -> None:
            if self.eviction_enabled:
                # A size limit is set: JAX's own put holds a file lock; keep its behaviour.
                return super().put(key, value)
            if not key:
                raise ValueError("key cannot be empty")
            final = pathlib.Path(self.path) / f"{key}{_ENTRY_SUFFIX}"
            if final.exists():
                return
            write_atomic(final, value)

    return _AtomicFileCache


def write_atomic(final: pathlib.Path, data: bytes) -> None:
    """Write `data` to `final` through a temporary file in the same folder and a rename, so a
    reader in another process sees either no file or the whole file. The temporary name
    (".tmp-*.part") matches no entry suffix, so no reader ever opens it."""
    fd, tmp = tempfile.mkstemp(dir=str(final.parent), prefix=".tmp-", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, final)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _install_atomic_cache(path: pathlib.Path) -> bool:
    """Make JAX use the atomic file cache at `path`; False if JAX's internals do not allow it."""
    cls = _atomic_cache_class()
    try:
        from jax._src import compilation_cache as cc
    except ImportError:
        return False
    needed = ("_cache_initialized_mutex", "_cache_initialized", "_cache", "reset_cache")
    if cls is None or not all(hasattr(cc, name) for name in needed):
        return False
    max_size = jax.config.jax_compilation_cache_max_size
    cc.reset_cache()
    with cc._cache_initialized_mutex:
        cc._cache = cls(str(path), max_size=max_size)
        cc._cache_initialized = True
    return True


def enable_compilation_cache(path=None) -> pathlib.Path | None:
    """Switch on JAX's persistent compilation cache, so a new process reuses compiled kernels.

    Call it once, before the first jaxfric computation (kernels compiled earlier in the process
    are not written). Every kernel is cached, however short its compilation, since jaxfric's
    start-up time is the sum of many small compilations.

    **Arguments:**

    - `path`: the cache folder; `None` uses the default folder
      (``$JAXFRIC_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxfric/jax-<jax version>``, else
      ``~/.cache/jaxfric/jax-<jax version>``). Created if missing (mode 0700: JAX's cache holds
      executable code and must only be writable by you).

    **Returns:**

    The cache folder as a `pathlib.Path`, or `None` if the environment variable
    ``JAXFRIC_NO_CACHE`` is ``1`` (or ``true``/``yes``/``on``), which turns the cache off even when
    `path` is given.

    Safe when several processes share the folder: entries are written to a temporary file and
    renamed into place, so a process never reads a half-written entry. The kernels of the first
    answers are also kept whole in its sub-folder ``jaxfric-aot`` (see `jaxfric._aot`), so that
    a new process does not trace them again.
    """
    if _cache_disabled_by_env():
        return None
    folder = pathlib.Path(path).expanduser() if path is not None else default_cache_dir()
    folder = folder.absolute()
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError as err:
        raise ValueError(
            f"enable_compilation_cache: path={str(folder)!r} cannot be created: {err}"
        ) from err
    if not os.access(folder, os.W_OK):
        raise ValueError(f"enable_compilation_cache: path={str(folder)!r} is not writable")
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # Cache every kernel: JAX's defaults skip compilations shorter than 1 s.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    jax.config.update("jax_enable_compilation_cache", True)
    _install_atomic_cache(folder)
    return folder
