"""Benchmark the MC-dropout sampler against T sequential full passes of the plain model.

For each width and T it prints, measured in the same run and interleaved so that all see the
same machine load: ms for T full forward passes of the unmodified Bayesian SegNet (eval, NCHW,
BatchNorm unfolded) with its dropout sampled two ways, (a) by ``nn.Dropout`` in training mode
(plain PyTorch MC dropout) and (a') from a seeded torch generator (``MCDropout``'s uniform masks,
several times faster than ``nn.Dropout``'s on CPUs: the stricter baseline); (b) ms for one
``Segmenter.segment(method='dropout')`` call (preprocessing, prefix sharing, chunked passes,
softmax, statistics, everything); the ratios (b)/(a) and (b)/(a'); and the process's peak RSS
(and CUDA memory) so far. Then, for the largest T, the cost of the statistics: the streaming
Welford accumulation (:class:`RunningConfidence`) with and without the softmax, next to
:func:`confidence_estimate` and a straightforward numpy Algorithm 1, as a share of (b); and the
same accumulation timed inside (b), where the network's tensors evict the running statistics
from the caches between passes. By default glibc's allocator is pinned (``--allocator``) so
that both sides are timed without the run-to-run lottery of page faults on freed buffers.

Runs without ROS, on CPU or CUDA (``--device auto``)::

    python bench/bench_sampler.py                          # the issue's table (CPU: minutes)
    python bench/bench_sampler.py --samples 1 2 3 4 5 6 7 8 9 10   # e.g. on a GPU
    python bench/bench_sampler.py --sweep                   # max_batch × channels_last at T=10
"""

from __future__ import annotations

import argparse
import contextlib
import platform
import resource
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from riskaware_nav.nodes.allocator import keep_freed_memory
from riskaware_nav.perception import uncertainty
from riskaware_nav.perception.checkpoint import LoadedModel, ModelMeta, preprocess
from riskaware_nav.perception.model import SegNet, bayesian_segnet
from riskaware_nav.perception.sampler import Segmenter
from riskaware_nav.perception.uncertainty import (
    RunningConfidence,
    confidence_estimate,
    probabilities,
)
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--widths', type=float, nargs='+', default=[1 / 8, 1 / 4])
    parser.add_argument('--samples', type=int, nargs='+', default=[1, 2, 5, 10])
    parser.add_argument('--size', type=int, nargs=2, default=[360, 480], metavar=('H', 'W'))
    parser.add_argument('--repeats', type=int, default=3, help='timed runs per cell (min kept)')
    parser.add_argument('--device', default='auto')
    parser.add_argument('--max-batch', type=int, default=None, help='default: per device')
    parser.add_argument(
        '--precision', default='float32', choices=['float32', 'float16', 'bfloat16']
    )
    parser.add_argument('--channels-last', choices=['on', 'off'], default='on')
    parser.add_argument('--sweep', action='store_true', help='try max_batch and channels_last')
    parser.add_argument('--threads', type=int, default=None, help='torch threads (default: all)')
    parser.add_argument(
        '--allocator',
        choices=['pinned', 'default'],
        default='pinned',
        help="pinned: glibc keeps freed memory mapped (as in the nodes), so (a)'s large NCHW "
        'buffers do not page-fault back in on some runs and not others; default: glibc as is',
    )
    parser.add_argument(
        '--clock',
        choices=['wall', 'cpu'],
        default='wall',
        help='cpu: process CPU time, robust to other load on a shared machine (use --threads 1)',
    )
    return parser.parse_args(argv)


def machine() -> str:
    """Describe the processor (lscpu's model name) and, if used, the GPU."""
    name = platform.processor() or platform.machine()
    cpuinfo = Path('/proc/cpuinfo')
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith('model name'):
                name = line.split(':', 1)[1].strip()
                break
    text = f'{name}, {torch.get_num_threads()} torch threads, torch {torch.__version__}'
    if torch.cuda.is_available():
        text += f', GPU {torch.cuda.get_device_name()}'
    return text


def sync(device: torch.device) -> None:
    if device.type == 'cuda':
        torch.cuda.synchronize(device)


def peak_memory_mib(device: torch.device) -> str:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    text = f'{rss:.0f}'
    if device.type == 'cuda':
        text += f' (CUDA {torch.cuda.max_memory_allocated(device) / 2**20:.0f})'
    return text


CLOCKS = {'wall': time.perf_counter, 'cpu': time.process_time}


def interleaved(
    runs: dict[str, Callable[[], object]], args: argparse.Namespace, device: torch.device
) -> dict[str, float]:
    """Time each run ``repeats`` times, alternating between them; return the min ms of each."""
    clock = CLOCKS[args.clock]
    times: dict[str, list[float]] = {name: [] for name in runs}
    for run in runs.values():  # warm-up
        run()
    for _ in range(args.repeats):
        for name, run in runs.items():
            sync(device)
            start = clock()
            run()
            sync(device)
            times[name].append((clock() - start) * 1e3)
    return {name: min(values) for name, values in times.items()}


def full_passes(
    model: SegNet, x: torch.Tensor, num_samples: int, device: torch.device, *, seeded: bool
) -> None:
    """(a) / (a'): T sequential forward passes of the unmodified model with sampled dropout."""
    generator = torch.Generator(device=device).manual_seed(0) if seeded else None
    for layer in model.dropout.values():
        layer.train(not seeded)  # nn.Dropout samples in training mode; BatchNorm stays in eval
    with torch.inference_mode():
        for _ in range(num_samples):
            model(x, generator=generator)
    model.eval()


def numpy_algorithm_1(probs: np.ndarray, costs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A straightforward numpy Algorithm 1, for comparison."""
    labels = probs.mean(axis=0).argmax(axis=0)
    uncertainty = (costs[:, None, None] * probs).std(axis=0).mean(axis=0)
    return costs[labels], uncertainty


def bench_width(width: float, args: argparse.Namespace, image: np.ndarray) -> Callable[[], None]:
    """Print the (a)/(b) table of one width; return its statistics benchmark, to run later."""
    torch.manual_seed(0)
    model = bayesian_segnet(width=width).eval()
    meta = ModelMeta(arch='bayesian_segnet', width=width, input_size=tuple(args.size))
    channels_last = args.channels_last == 'on'
    segmenter = Segmenter(
        LoadedModel(model, meta),
        [],
        device=args.device,
        max_batch=args.max_batch,
        precision=args.precision,
        channels_last=channels_last,
    )
    device = segmenter.device
    model.to(device)
    x = preprocess(image, meta).to(device).contiguous()  # (a) runs in NCHW
    print(
        f'\nwidth {width:g}: max_batch={segmenter.max_batch} '
        f'channels_last={segmenter.channels_last} precision={segmenter.precision}'
    )
    header = ('T', '(a) ms', "(a') ms", '(b) ms', '(b)/(a)', "(b)/(a')", 'peak RSS MiB')
    print('{:>3} {:>9} {:>9} {:>9} {:>8} {:>9} {:>13}'.format(*header))
    sampler_ms = 0.0
    for num_samples in args.samples:
        ms = interleaved(
            {
                'a': lambda t=num_samples: full_passes(model, x, t, device, seeded=False),
                'seeded': lambda t=num_samples: full_passes(model, x, t, device, seeded=True),
                'b': lambda t=num_samples: segmenter.segment(
                    image, method='dropout', num_samples=t
                ),
            },
            args,
            device,
        )
        sampler_ms = ms['b']
        a, seeded, b = ms['a'], ms['seeded'], ms['b']
        print(
            f'{num_samples:>3} {a:>9.1f} {seeded:>9.1f} {b:>9.1f} {b / a:>8.2f} '
            f'{b / seeded:>9.2f} {peak_memory_mib(device):>13}'
        )
    if args.precision != 'float32':
        compare_precision(segmenter, LoadedModel(model, meta), image, max(args.samples))
    samples = max(args.samples)
    return lambda: bench_statistics(model, x, image, segmenter, samples, sampler_ms, args)


def compare_precision(
    segmenter: Segmenter, loaded: LoadedModel, image: np.ndarray, num_samples: int
) -> None:
    """Print how far the 16-bit sampler's result is from the float32 one (same seed)."""
    reference = Segmenter(loaded, [], device=segmenter.device, max_batch=segmenter.max_batch)
    low = segmenter.segment(image, method='dropout', num_samples=num_samples)
    full = reference.segment(image, method='dropout', num_samples=num_samples)
    agreement = (low.labels == full.labels).mean()
    error = np.abs(low.uncertainty - full.uncertainty).mean() / full.uncertainty.mean()
    print(
        f'{segmenter.precision} vs float32 at T={num_samples}: labels agree on {agreement:.1%}'
        f' of pixels, mean |ΔV̂| = {error:.1%} of mean V̂ (untrained weights)'
    )


@contextlib.contextmanager
def timed_statistics(
    device: torch.device, clock: Callable[[], float]
) -> Iterator[dict[str, float]]:
    """Add up the ms spent in the softmax + statistics (RunningConfidence.update_logits and
    .result) and in the softmax's exp and channel sum alone, while the context is open."""
    spent = {'softmax + streaming': 0.0, 'exp and sum': 0.0}
    patched = [
        (RunningConfidence, 'update_logits', 'softmax + streaming'),
        (RunningConfidence, 'result', 'softmax + streaming'),
        (uncertainty, '_exp_and_total', 'exp and sum'),  # looked up at each call
    ]
    originals = [getattr(owner, name) for owner, name, _ in patched]

    def timed(function: Callable[..., object], key: str) -> Callable[..., object]:
        def run(*args: object, **kwargs: object) -> object:
            sync(device)
            start = clock()
            try:
                return function(*args, **kwargs)
            finally:
                sync(device)
                spent[key] += 1e3 * (clock() - start)

        return run

    for (owner, name, key), function in zip(patched, originals, strict=True):
        setattr(owner, name, timed(function, key))
    try:
        yield spent
    finally:
        for (owner, name, _), function in zip(patched, originals, strict=True):
            setattr(owner, name, function)


def bench_statistics(
    model: SegNet,
    x: torch.Tensor,
    image: np.ndarray,
    segmenter: Segmenter,
    num_samples: int,
    sampler_ms: float,
    args: argparse.Namespace,
) -> None:
    """Time Algorithm 1 on T real outputs, as a share of the sampler's time at that T."""
    device = segmenter.device
    generator = torch.Generator(device=device).manual_seed(0)
    layout = torch.channels_last if segmenter.channels_last else torch.contiguous_format
    with torch.inference_mode():
        logits = [
            model(x, generator=generator).contiguous(memory_format=layout)
            for _ in range(num_samples)
        ]
    probs = [probabilities(z) for z in logits]
    stacked = torch.cat(probs)
    host = stacked.cpu().numpy()

    def streaming(outputs: list[torch.Tensor], softmax: bool) -> None:
        running = RunningConfidence(DEFAULT_CLASS_COSTS)
        for output in outputs:
            if softmax:  # as the sampler does
                running.update_logits(output)
            else:
                running.update(output)
        running.result()

    ms = interleaved(
        {
            'streaming': lambda: streaming(probs, softmax=False),
            'softmax + streaming': lambda: streaming(logits, softmax=True),
            'confidence_estimate': lambda: confidence_estimate(stacked, DEFAULT_CLASS_COSTS),
            'numpy Algorithm 1': lambda: numpy_algorithm_1(host, DEFAULT_CLASS_COSTS),
        },
        args,
        device,
    )
    print(f'\nwidth {model.width:g}: statistics for T={num_samples} ({tuple(stacked.shape)}):')
    for name, value in ms.items():
        print(f'  {name:<22} {value:8.1f} ms = {value / sampler_ms:6.1%} of (b)')
    # The same work inside the sampler, where the network's tensors have pushed the running
    # statistics out of the caches between passes.
    runs = []
    clock = CLOCKS[args.clock]
    with timed_statistics(device, clock) as spent:
        for _ in range(args.repeats):
            spent.update(dict.fromkeys(spent, 0.0))
            sync(device)
            start = clock()
            segmenter.segment(image, method='dropout', num_samples=num_samples)
            sync(device)
            runs.append((1e3 * (clock() - start), dict(spent)))
    total, inside = min(runs, key=lambda run: run[0])
    print(f'  inside the fastest of {args.repeats} (b) runs ({total:.1f} ms):')
    with_softmax = inside['softmax + streaming']
    for name, value in (
        ('streaming', with_softmax - inside['exp and sum']),
        ('softmax + streaming', with_softmax),
    ):
        print(f'  {name:<22} {value:8.1f} ms = {value / total:6.1%} of it')


def sweep(args: argparse.Namespace, image: np.ndarray) -> None:
    """Time T=10 for each max_batch and layout, to choose the per-device defaults."""
    for width in args.widths:
        torch.manual_seed(0)
        model = bayesian_segnet(width=width).eval()
        loaded = LoadedModel(
            model, ModelMeta(arch='bayesian_segnet', width=width, input_size=tuple(args.size))
        )
        runs: dict[str, Callable[[], object]] = {}
        for channels_last in (False, True):
            for max_batch in (1, 2, 5, 10):
                segmenter = Segmenter(
                    loaded,
                    [],
                    device=args.device,
                    max_batch=max_batch,
                    precision=args.precision,
                    channels_last=channels_last,
                )
                runs[f'channels_last={channels_last!s:<5} max_batch={max_batch:>2}'] = (
                    lambda s=segmenter: s.segment(image, method='dropout', num_samples=10)
                )
        device = segmenter.device
        ms = interleaved(runs, args, device)
        print(f'\nwidth {width:g}, T=10:')
        for name, value in sorted(ms.items(), key=lambda item: item[1]):
            print(f'  {name}: {value:7.1f} ms')


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    pinned = args.allocator == 'pinned' and keep_freed_memory()
    allocator = (
        'pinned (riskaware_nav.nodes.allocator, as the nodes)' if pinned else 'glibc default'
    )
    if args.threads:
        torch.set_num_threads(args.threads)
    image = np.random.default_rng(0).integers(0, 256, size=(*args.size, 3), dtype=np.uint8)
    print(f'machine: {machine()}')
    print(f'allocator: {allocator}')
    print(
        f'input {args.size[0]}×{args.size[1]}, min of {args.repeats} interleaved runs, '
        f'{args.clock} clock'
    )
    if args.sweep:
        sweep(args, image)
        return 0
    # The statistics run last, so that the peak RSS in the tables is that of the sampling.
    statistics = [bench_width(width, args, image) for width in args.widths]
    for run in statistics:
        run()
    return 0


if __name__ == '__main__':
    sys.exit(main())
