"""The graph across a limited radio link: UAV host A to UGV host B, two network namespaces.

Host A runs segmentation_node and a 360×480 camera at 2 Hz, host B planner_node and a
map_server-QoS OccupancyGrid subscriber; each host has its own /dev/shm, so everything between
them crosses a veth pair limited with ``tc qdisc ... tbf`` (test/two_hosts.py). Phases:
unlimited, 10 Mbit/s, 2 Mbit/s, the link down for 15 s, then 2 Mbit/s again (recovery).

Prints per phase: frames sent, the fraction whose grid, plan and both arrived on B, median and
p90 latency (camera stamp → arrival on B, on the shared wall clock), the segmentation node's
processed / dropped counts (its /diagnostics), and the bytes per map (as host A's own
subscribers got them).

``--config link``: config/fastdds_link.xml + config/link.yaml over riskaware_nav.yaml (the
planner on /risk_costmap/compact, 180×240 maps). ``--config defaults``: the shipped
riskaware_nav.yaml and fastdds_large_data.xml (360×480 maps, the planner in ``auto``).

``--camera-hz``: the camera's rate; ``--map-size H W``, ``--param NAME:=VALUE``: an overlay for
the segmentation node (``num_samples:=2`` keeps up with 4 Hz on a loaded 2-core machine);
``--controller BYTES MS``: the link profile's flow controller set to BYTES per MS ms (a copy of
the profile); ``--no-outage``: the rate phases only. "A sent" is what host A's end of the veth
pair sent per phase (after the settling), all DDS traffic to B: on an unlimited link with more
map bytes than the flow controller lets through, the flow controller's real rate.

Run as root: scripts/with_env.sh python bench/bench_link.py [--config link] [--seconds 20]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from two_hosts import (
    REPO,
    Phase,
    TwoHosts,
    map_bytes,
    netns_unavailable,
    paced_frames,
    paced_profile,
    run_phases,
    start_graph,
    stop_by_pid,
    wait_until_planning,
)

CONFIGS = {
    'link': (['riskaware_nav.yaml', 'link.yaml'], 'fastdds_link.xml'),
    'defaults': (['riskaware_nav.yaml'], 'fastdds_large_data.xml'),
}


def percentile(values: list[float], q: float) -> float:
    """The q-quantile (0..1) of values, linear between order statistics."""
    ordered = sorted(values)
    position = q * (len(ordered) - 1)
    low = int(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--config', choices=CONFIGS, default='link')
    parser.add_argument('--seconds', type=float, default=20.0, help='per phase (not the outage)')
    parser.add_argument('--rates', type=float, nargs='+', default=[10.0, 2.0], help='Mbit/s')
    parser.add_argument('--camera-hz', type=float, default=2.0)
    parser.add_argument('--map-size', type=int, nargs=2, metavar=('H', 'W'))
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE')
    parser.add_argument('--controller', type=int, nargs=2, metavar=('BYTES', 'MS'))
    parser.add_argument('--no-outage', action='store_true')
    args = parser.parse_args()
    if reason := netns_unavailable():
        print(f'bench_link: {reason}', file=sys.stderr)
        return 2
    params, profile = CONFIGS[args.config]
    config = REPO / 'config'
    phases = [Phase('unlimited', None, args.seconds)]
    phases += [Phase(f'{rate:g} Mbit/s', rate, args.seconds) for rate in args.rates]
    last = args.rates[-1] if args.rates else None
    if not args.no_outage:
        phases += [Phase('link down 15 s', last, 17.0, link_up=False)]  # 2 s settle + 15 s
        phases += [Phase('recovery', last, args.seconds)]
    with tempfile.TemporaryDirectory(prefix='bench_link-') as folder, TwoHosts() as hosts:
        out = Path(folder)
        files = [config / p for p in params]
        profile_path = config / profile
        overlay = [item.replace(':=', ': ') for item in args.param]
        overlay += [f'map_size: {args.map_size}'] if args.map_size else []
        if overlay:
            files.append(out / 'overlay.yaml')
            files[-1].write_text(
                'segmentation_node:\n  ros__parameters:\n'
                + ''.join(f'    {line}\n' for line in overlay)
            )
        if args.controller:
            profile_path = paced_profile(out, *args.controller)
        processes = start_graph(hosts, out, files, profile_path, args.camera_hz)
        wait_until_planning(out, processes, timeout=120)
        results = run_phases(hosts, out, phases)
        sizes = map_bytes(out)
        paced = paced_frames(out)
        codes = stop_by_pid(processes)
    extra = ''.join(f', {line}' for line in overlay)
    if args.controller:
        extra += f', flow controller {args.controller[0]} B / {args.controller[1]} ms'
    load = ', '.join(f'{x:.1f}' for x in os.getloadavg())
    print(
        f'config {args.config}: {" + ".join(params)}, {profile}{extra}; '
        f'camera {args.camera_hz:g} Hz; load {load}'
    )
    print(
        f'{"phase":<16}{"sent":>5}{"grid":>7}{"plan":>7}{"both":>7}'
        f'{"grid med/p90 ms":>18}{"plan med/p90 ms":>18}{"processed":>11}{"dropped":>9}'
        f'{"1st grid s":>11}{"A sent Mbit/s":>15}'
    )
    for r in results:
        share = [f'{n / r.sent:.0%}' if r.sent else '–' for n in (r.grid, r.plan, r.both)]
        grid, plan = (
            f'{statistics.median(v):.0f} / {percentile(v, 0.9):.0f}' if v else '–'
            for v in (r.grid_latency_ms, r.plan_latency_ms)
        )
        first = f'{r.first_grid_s:.1f}' if r.first_grid_s is not None else '–'
        print(
            f'{r.phase.name:<16}{r.sent:>5}{share[0]:>7}{share[1]:>7}{share[2]:>7}'
            f'{grid:>18}{plan:>18}{r.processed:>11}{r.dropped:>9}{first:>11}'
            f'{r.sent_mbit:>15.2f}'
        )
    print('bytes per map (median): ' + ', '.join(f'{k} {v:,.0f}' for k, v in sizes.items()))
    print(f'frames whose link maps the pacer dropped: {paced}')
    print(f'exit codes: {codes}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
