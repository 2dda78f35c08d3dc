"""A memory trace for long-running processes (router, server), off unless ``EXPLOREGS_MEMTRACE=SECONDS`` is set.

Every SECONDS it writes one ``[memtrace NAME]`` line to stderr: the resident set size and where it is
(``/proc/self/smaps_rollup``: anonymous, file-backed, shared memory), what pyarrow's memory pool holds, the live
threads and the caller's own counts (queued messages, missions held). With ``EXPLOREGS_MEMTRACE_FRAMES=N`` it also
runs ``tracemalloc`` (N frames a site) and lists the Python allocation sites grown since the first trace (numpy
arrays included; pyarrow's and Zenoh's native buffers are not Python's); that slows an allocating process
severalfold (a store-only server behind by minutes), so it is for finding a site, not for timing.
RSS growing while the Python heap stays flat points at native memory (an allocator, a library's buffers).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable

ENV = "EXPLOREGS_MEMTRACE"
FRAMES_ENV = "EXPLOREGS_MEMTRACE_FRAMES"


def rss_mb() -> float:
    """This process's resident set size, MiB (``/proc/self/statm``; 0 where there is none)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def _malloc() -> str:
    """glibc's heap: bytes in use and bytes free but kept (``mallinfo2``, every arena), and mmapped blocks."""
    import ctypes

    class Info(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                    "fsmblks", "uordblks", "fordblks", "keepcost")]

    try:
        f = ctypes.CDLL("libc.so.6").mallinfo2
    except (OSError, AttributeError):
        return ""
    f.restype = Info
    i = f()
    return (f"malloc in use {i.uordblks / 2**20:.1f}, free kept {i.fordblks / 2**20:.1f}, mmapped "
            f"{i.hblkhd / 2**20:.1f} MiB")


def trim_heap() -> bool:
    """Give the free memory glibc keeps in its heaps (every arena, whole free pages) back to the OS
    (``malloc_trim(0)``); returns whether any was released. False where there is no glibc."""
    import ctypes

    try:
        return bool(ctypes.CDLL("libc.so.6").malloc_trim(0))
    except (OSError, AttributeError):
        return False


M_ARENA_MAX = -8  # glibc's mallopt parameter
HEAP_ARENAS = 2
"""glibc heaps (arenas) the router and the server use. By default glibc gives each new thread its own arena, up to
8 per core: Zenoh's routing threads each filled and kept one, and the router's memory grew for about five minutes of
a soak (32.4 -> 35.8 MB, then flat); with two it levelled within two minutes (32.4 -> 33.0 MB, +0.2%/min over a
6-minute life: ``benchmarks/soak.py --faults server:0.5 --minutes 7`` with ``EXPLOREGS_MEMTRACE=20``)."""


def limit_arenas(n: int = HEAP_ARENAS) -> bool:
    """Cap glibc's arenas at ``n`` for the threads this process starts from now on (``mallopt(M_ARENA_MAX)``; call it
    before the threads start); returns whether glibc took it. False where there is no glibc."""
    import ctypes

    if n < 1:
        raise ValueError(f"arenas: at least 1, got {n}")
    try:
        return bool(ctypes.CDLL("libc.so.6").mallopt(M_ARENA_MAX, n))
    except (OSError, AttributeError):
        return False


def system_arrow_pool() -> bool:
    """Route pyarrow's allocations to glibc (its default pool is mimalloc, which keeps per-thread heaps): the server
    writes each mission's Parquet tables on that mission's thread, and with mimalloc 16 threads writing tables held
    ~105 MB that moved by +-6 MB from one wave of threads to the next, against ~52 MB steady to 0.3 MB on glibc
    capped at two arenas (``tests/test_faults.py::test_arrow_tables_on_many_threads_hold_steady``).
    Before pyarrow is imported this sets ``ARROW_DEFAULT_MEMORY_POOL`` (unless set); after, it swaps the default
    pool. Returns whether pyarrow's pool is glibc's now (False: pyarrow not yet imported, the variable set)."""
    if "pyarrow" not in sys.modules:
        os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")
        return False
    import pyarrow as pa

    pa.set_memory_pool(pa.system_memory_pool())
    return True


def steady_heap(n_arenas: int = HEAP_ARENAS) -> None:
    """The allocator settings of a long-running process (router, server), called first thing: glibc capped at
    ``n_arenas`` arenas (:func:`limit_arenas`), pyarrow on glibc (:func:`system_arrow_pool`), and glibc's free heap
    given back every :data:`TRIM_EVERY` s (:func:`start_heap_trimmer`)."""
    limit_arenas(n_arenas)
    system_arrow_pool()
    start_heap_trimmer()


def arenas() -> int:
    """The glibc arenas (heaps) this process has made (``malloc_info``); 0 where there is no glibc."""
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.open_memstream.restype = ctypes.c_void_p
        libc.malloc_info.argtypes = [ctypes.c_int, ctypes.c_void_p]
        libc.fclose.argtypes = [ctypes.c_void_p]
        libc.free.argtypes = [ctypes.c_void_p]
    except (OSError, AttributeError):
        return 0
    buf, size = ctypes.c_void_p(), ctypes.c_size_t()
    stream = libc.open_memstream(ctypes.byref(buf), ctypes.byref(size))
    if not stream:
        return 0
    libc.malloc_info(0, stream)
    libc.fclose(stream)
    text = ctypes.string_at(buf, size.value).decode(errors="replace")
    libc.free(buf)
    return text.count("<heap nr=")


TRIM_EVERY = 10.0
"""s between returns of glibc's free heap memory in the long-running processes (router, server): Zenoh's routing
threads and the server's mission threads fragment glibc's arenas (its free memory kept grew 1.6 -> 3.8 MiB in a
33 MiB router over a 9-minute soak and 4 -> 14 MiB in a 180 MiB server, ``benchmarks/soak.py`` with this trace);
a trim takes about 2 ms."""


def start_heap_trimmer(every: float = TRIM_EVERY) -> threading.Thread:
    """A daemon thread that calls :func:`trim_heap` every ``every`` s for the life of the process."""

    def trim() -> None:
        while True:
            time.sleep(every)
            trim_heap()

    t = threading.Thread(target=trim, name="heap-trim", daemon=True)
    t.start()
    return t


def native_mb() -> str:
    """Where the resident memory is (anonymous, file-backed, shared memory), glibc's heap (in use, free but kept)
    and what pyarrow's memory pool holds, when pyarrow is loaded."""
    parts = []
    try:
        with open("/proc/self/smaps_rollup") as f:
            kb = {k.rstrip(":"): int(v) for k, v, *_ in (line.split() for line in f)
                  if k.endswith(":") and v.isdigit()}
        parts.append(f"anon {kb.get('Anonymous', 0) / 1024:.1f}, file {kb.get('Pss_File', 0) / 1024:.1f}, "
                     f"shmem {kb.get('Pss_Shmem', 0) / 1024:.1f} MiB")
    except (OSError, ValueError):
        pass
    parts.append(_malloc())
    pa = sys.modules.get("pyarrow")
    if pa is not None:
        pool = pa.default_memory_pool()
        parts.append(f"pyarrow {pool.backend_name} pool {pool.bytes_allocated() / 2**20:.1f} MiB "
                     f"(peak {pool.max_memory() / 2**20:.1f})")
    return "; ".join(p for p in parts if p)


def _positive(name: str, kind: type) -> float | int | None:
    value = os.environ.get(name)
    if not value:
        return None
    try:
        v = kind(value)
        if v <= 0:
            raise ValueError
        return v
    except ValueError:
        print(f"[memtrace] {name}={value!r} is not a positive {kind.__name__}: ignored", file=sys.stderr, flush=True)
        return None


def start_from_env(name: str, extra: Callable[[], str] | None = None, top: int = 8) -> bool:
    """Start the trace thread when ``EXPLOREGS_MEMTRACE`` names a period in seconds; returns whether it started.
    ``extra`` adds the caller's own counts to each line. A value that is not a positive number is said on stderr
    and ignored."""
    every = _positive(ENV, float)
    if every is None:
        return False
    frames = _positive(FRAMES_ENV, int)
    if frames:
        import tracemalloc

        tracemalloc.start(frames)
        mine = [tracemalloc.Filter(False, tracemalloc.__file__), tracemalloc.Filter(False, __file__)]

    def trace() -> None:
        first = tracemalloc.take_snapshot().filter_traces(mine) if frames else None
        t0 = time.monotonic()
        while True:
            time.sleep(every)
            line = (f"[memtrace {name}] t={time.monotonic() - t0:.0f} s rss {rss_mb():.1f} MiB ({native_mb()}), "
                    f"threads {threading.active_count()}" + (f"; {extra()}" if extra else ""))
            if frames:
                snap = tracemalloc.take_snapshot().filter_traces(mine)
                line += f"; python heap {tracemalloc.get_traced_memory()[0] / 2**20:.1f} MiB, grown since the first:"
                for s in snap.compare_to(first, "traceback")[:top]:
                    where = " <- ".join(f"{os.path.basename(f.filename)}:{f.lineno}" for f in reversed(s.traceback)
                                        if "threading.py" not in f.filename)
                    line += f"\n[memtrace {name}]   {s.size_diff / 2**20:+8.2f} MiB {s.count_diff:+7d} blocks  {where}"
            print(line, file=sys.stderr, flush=True)

    threading.Thread(target=trace, name="memtrace", daemon=True).start()
    return True
