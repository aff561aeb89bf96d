"""Decoding compact layers: the bounded inflate against inflating everything, bombs and maps.

For a 10×10 map whose labels are a zlib bomb (``--bomb-mib`` MiB of zeros, about 1 KiB per MiB
on the wire), times ``decode_layers`` (which inflates one byte past the map's cells and refuses
the rest) and ``zlib.decompress`` of the same labels (what it did before), with their peak
Python memory (tracemalloc). For a real-sized 360×480 map, times inflating its two layers
whole and bounded (what the bound costs a good map), and ``decode_layers`` in all. Prints the
medians of one run.

Run: scripts/with_env.sh python bench/bench_zlib_bomb.py [--bomb-mib 256] [--repeats 20]
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc
import zlib
from collections.abc import Callable

import numpy as np

from riskaware_nav.maps.compact import CompactMapError, decode_layers, encode_layers


def zlib_bomb(size: int) -> bytes:
    """zlib data of ``size`` zero bytes, compressed a MiB at a time."""
    deflate = zlib.compressobj(9)
    chunk = bytes(1 << 20)
    return b''.join(deflate.compress(chunk) for _ in range(size >> 20)) + deflate.flush()


def measure(work: Callable[[], object], repeats: int) -> tuple[float, int]:
    """The median seconds of ``work`` and its peak traced memory in bytes (one more run)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    tracemalloc.start()
    try:
        work()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return statistics.median(times), peak


def refused(decode: Callable[[], object]) -> Callable[[], None]:
    """``decode``, which must raise CompactMapError."""

    def run() -> None:
        try:
            decode()
        except CompactMapError:
            return
        raise AssertionError('the bomb was not refused')

    return run


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bomb-mib', type=int, default=256)
    parser.add_argument('--repeats', type=int, default=20)
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    small = encode_layers(np.ones((10, 10), np.uint8), np.zeros((10, 10), np.float32))
    bomb = small._replace(labels=zlib_bomb(args.bomb_mib << 20))
    print(f'bomb: {len(bomb.labels)} bytes inflating to {args.bomb_mib} MiB, for a 10×10 map')
    bounded, bounded_peak = measure(refused(lambda: decode_layers(bomb, 10, 10)), args.repeats)
    whole, whole_peak = measure(lambda: zlib.decompress(bomb.labels), 1)
    print(
        f'  decode_layers (bounded): {bounded * 1e3:9.3f} ms, peak {bounded_peak / 1024:9.1f} KiB'
    )
    print(f'  zlib.decompress (whole): {whole * 1e3:9.3f} ms, peak {whole_peak / 1024:9.1f} KiB')

    labels = np.repeat(rng.integers(0, 12, (36, 48), dtype=np.uint8), 10, axis=0).repeat(10, 1)
    uncertainty = (rng.random((360, 480)) ** 3).astype(np.float32)
    layers = encode_layers(labels, uncertainty)
    planes = (layers.labels, layers.uncertainty)
    good, _ = measure(lambda: decode_layers(layers, 360, 480), args.repeats * 10)
    plain, _ = measure(lambda: [zlib.decompress(p) for p in planes], args.repeats * 10)
    bounded, _ = measure(
        lambda: [zlib.decompressobj().decompress(p, 360 * 480) for p in planes],
        args.repeats * 10,
    )
    print(
        f'360×480 map, its two layers: zlib.decompress {plain * 1e3:.3f} ms, '
        f'decompressobj().decompress(data, H×W) {bounded * 1e3:.3f} ms; '
        f'decode_layers in all {good * 1e3:.3f} ms'
    )


if __name__ == '__main__':
    main()
