"""Fused maps from a synthetic flight: fusion time, A* across the map, fused vs per-frame accuracy.

One run: a 200 m × 200 m world at 0.1 m (a 2000 × 2000 fused map), a lawnmower flight at 60 m
with 360 × 480 frames (70° horizontal field of view, 10° pitch), written as a flight bag and
evaluated with ``riskaware_nav.evaluation.flight.evaluate_flight`` (the shipped weights, MC dropout
T = 5, λ = 8) under every fusion rule. Prints, measured in this run:

- projection + fusion of one frame into the 2000 × 2000 map, median ms per rule over the flight
  (wall clock and CPU time); ``log_probability``'s frames update only the posteriors, its
  layers are made when the map is read (``FusedMap.read_layers``): the CPU time of a read after
  every frame and after every k frames (k: mapping_node's default ``publish_rate`` at the
  flight's frame rate), and the frame's time with its share of the reads; and the time to make
  each map (its memory is written then, not by the first frames over new ground);
  (timed alone, as in a mapping_node; and as evaluate_flight saw it, between segmentations) and
  its ratio to the 10 ms target; and, robust to the machine's load, the same for one frame
  interleaved with one plain single-channel ``cv2.warpPerspective`` of it into the same window
  (the least a warp-based projection costs), as a ratio;
- A* across the whole fused (``bayesian``) map, corner to corner of the covered area: the
  project planner and pyastar2d (8-connected, the same cost model) on the same pairs, the
  median of pyastar2d's time ÷ the project planner's;
- per-frame pixel accuracy and each rule's fused accuracy, and their ratio; surprise per rule.

Run: nice -n 10 scripts/with_env.sh python bench/bench_mapping.py [--pairs 10] [--frames-step 25]
[--fusion-only: the fusion times alone, without segmenting or evaluating the flight]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pyastar2d

from riskaware_nav.evaluation import Setting, evaluate_flight
from riskaware_nav.io.bags import read_frames
from riskaware_nav.maps.fusion import FUSION_RULES, FusedMap, quantise_probabilities
from riskaware_nav.maps.projection import (
    CameraModel,
    CameraPose,
    GroundView,
    Projection,
    camera_pose,
    ground_homography,
    project_layers,
    view_ground,
)
from riskaware_nav.nodes.allocator import keep_freed_memory
from riskaware_nav.nodes.mapping_table import MAPPING_PARAMETERS
from riskaware_nav.perception.loading import load_segmenter
from riskaware_nav.planning.planner import plan
from riskaware_nav.semantics.classes import DEFAULT_CLASS_COSTS
from riskaware_nav.synthesis.flight import (
    lawnmower,
    make_world,
    pinhole,
    read_flight,
    write_flight_bag,
)

TARGET_MS = 10.0


def rule_layers(
    rule: str, labels: np.ndarray, uncertainty: np.ndarray
) -> tuple[list[np.ndarray], np.ndarray | None]:
    """What a rule's projection warps, and (log_probability) the frame's uint8 probabilities.

    log_probability warps nothing (the core projects each cell); its probabilities: 0.7 on
    the label, the rest even, quantised as segmentation_node sends them (not timed: the node
    receives them).
    """
    if rule != 'log_probability':
        return [labels, DEFAULT_CLASS_COSTS[labels], uncertainty], None
    classes = len(DEFAULT_CLASS_COSTS)
    soft = np.full((*labels.shape, classes), 0.3 / (classes - 1), np.float32)
    np.put_along_axis(soft, labels[..., None].astype(np.int64), 0.7, -1)
    return [], quantise_probabilities(soft)


def place(
    camera: CameraModel, pose: CameraPose, fused: FusedMap, layers: list[np.ndarray]
) -> Projection | GroundView:
    """The frame projected as its map's rule reads it (as mapping_node does)."""
    if fused.rule == 'log_probability':
        return view_ground(camera, pose, fused.area, max_range=200.0)
    return project_layers(camera, pose, fused.area, layers, max_range=200.0)


def corner_pairs(known: np.ndarray, n: int, seed: int) -> list[tuple[tuple[int, int], ...]]:
    """Pairs between cells near opposite corners of the covered area (the longest paths)."""
    rows, cols = np.nonzero(known)
    rng = np.random.default_rng(seed)
    pairs = []
    corners = [(rows - cols).argmin(), (rows - cols).argmax(), (rows + cols).argmin()]
    corners.append((rows + cols).argmax())
    for k in range(n):
        a, b = (corners[0], corners[1]) if k % 2 == 0 else (corners[2], corners[3])
        jitter = rng.integers(0, 200, 2)
        near_a = np.argsort(np.abs(rows - rows[a]) + np.abs(cols - cols[a]))[jitter[0]]
        near_b = np.argsort(np.abs(rows - rows[b]) + np.abs(cols - cols[b]))[jitter[1]]
        pairs.append(
            ((int(rows[near_a]), int(cols[near_a])), (int(rows[near_b]), int(cols[near_b])))
        )
    return pairs


def flight_fusion_ms(
    bag: Path, rules: tuple[str, ...], read_every: int = 0
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Projection + fusion of every frame of the bag into fresh maps, timed alone: wall-clock
    and CPU seconds (the process's; on a loaded machine the wall clock also counts the waits
    for a core). ``read_every`` > 0: the map is read (``read_layers``) after every that many
    frames, its CPU seconds under ``'<rule> read'`` in both; ``'<rule> made'``: making the map.

    evaluate_flight times the same work between segmentations, where torch's OpenMP threads
    still spin on the cores; a mapping_node runs in a process of its own. Layers: the frame's
    ground-truth labels, their class costs and a random V̂ (:func:`rule_layers`).
    """
    flight = read_flight(bag)
    frames = [f for f in read_frames(bag) if f.labels is not None and f.stamp_ns is not None]
    rng = np.random.default_rng(0)
    times: dict[str, list[float]] = {rule: [] for rule in rules}
    cpu: dict[str, list[float]] = {rule: [] for rule in rules}
    for rule in rules:
        t0, c0 = time.perf_counter(), time.process_time()
        fused = FusedMap(flight.world_geometry, rule, DEFAULT_CLASS_COSTS)
        times[f'{rule} made'] = [time.perf_counter() - t0]
        cpu[f'{rule} made'] = [time.process_time() - c0]
        times[f'{rule} read'], cpu[f'{rule} read'] = [], []
        for n, frame in enumerate(frames, 1):
            assert frame.labels is not None and frame.stamp_ns is not None
            labels = np.minimum(frame.labels, 11)
            layers, quanta = rule_layers(rule, labels, rng.random(labels.shape, np.float32))
            pose = camera_pose(*flight.poses[frame.stamp_ns])
            t0, c0 = time.perf_counter(), time.process_time()
            fused.fuse(place(flight.camera, pose, fused, layers), quanta)
            times[rule].append(time.perf_counter() - t0)
            cpu[rule].append(time.process_time() - c0)
            if read_every and n % read_every == 0:
                t0, c0 = time.perf_counter(), time.process_time()
                fused.read_layers()
                times[f'{rule} read'].append(time.perf_counter() - t0)
                cpu[f'{rule} read'].append(time.process_time() - c0)
    return times, cpu


def print_reads(bag: Path) -> None:
    """log_probability's frames and reads over the flight: a read after every frame, and after
    every k frames (mapping_node's default publish_rate at the flight's frame rate); wall ms
    (the core's threads: fusion_core.in_parallel) and CPU ms."""
    stamps = sorted(read_flight(bag).poses)
    publish_rate = {spec.name: spec for spec in MAPPING_PARAMETERS}['publish_rate'].default
    assert isinstance(publish_rate, float)
    period = float(np.median(np.diff(stamps))) / 1e9
    k = max(1, round(1 / (publish_rate * period)))
    print("log_probability's layers made when the map is read (read_layers), wall / CPU ms:")
    for every, why in (
        (1, 'one publish a frame'),
        (k, f'{publish_rate:g} Hz at {1 / period:g} Hz'),
    ):
        figures = []
        for clock in flight_fusion_ms(bag, ('log_probability',), every):
            frames, reads = clock['log_probability'], clock['log_probability read']
            share = 1e3 * (sum(frames) + sum(reads)) / len(frames)
            figures.append((statistics.median(frames), statistics.median(reads), share))
        (frame, read, share), (frame_cpu, read_cpu, share_cpu) = figures
        print(
            f'  a read every {every} frame(s) ({why}): frame {1e3 * frame:.2f} / '
            f'{1e3 * frame_cpu:.2f} (median), read {1e3 * read:.2f} / {1e3 * read_cpu:.2f} '
            f'(median); frame + its share of the reads {share:.2f} / {share_cpu:.2f} (mean)'
        )


def against_one_warp(segmented: FusedMap, camera: CameraModel, pose: CameraPose) -> None:
    """Projection + fusion of one frame (and its read) vs one plain single-channel warp of it,
    interleaved."""
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 12, (camera.height, camera.width)).astype(np.uint8)
    cost = DEFAULT_CLASS_COSTS[labels].astype(np.float32)
    uncertainty = rng.random(labels.shape, dtype=np.float32)
    area = segmented.area
    window = project_layers(camera, pose, area, [labels], max_range=200.0).window
    to_ground = np.array(
        [
            [area.resolution, 0.0, area.origin_x + (window.col0 + 0.5) * area.resolution],
            [
                0.0,
                -area.resolution,
                area.origin_y + (area.height - window.row0 - 0.5) * area.resolution,
            ],
            [0.0, 0.0, 1.0],
        ]
    )
    to_pixel = ground_homography(camera, pose) @ to_ground
    flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    print(f'one nadir-ish frame, window {window.rows} × {window.cols} cells, 30 interleaved runs:')
    for rule in FUSION_RULES:
        fused = FusedMap(area, rule, DEFAULT_CLASS_COSTS)
        layers, quanta = rule_layers(rule, labels, uncertainty)
        ours, warp = [], []
        for _ in range(30):
            t0 = time.perf_counter()
            fused.fuse(place(camera, pose, fused, layers), quanta)
            fused.read_layers()  # log_probability: its layers (the others' are made already)
            t1 = time.perf_counter()
            cv2.warpPerspective(cost, to_pixel, (window.cols, window.rows), flags=flags)
            t2 = time.perf_counter()
            ours.append(t1 - t0)
            warp.append(t2 - t1)
        ratio = statistics.median(ours) / statistics.median(warp)
        print(
            f'  {rule:16s} {1e3 * statistics.median(ours):6.2f} ms = {ratio:5.1f}× one plain '
            f'float32 warp ({1e3 * statistics.median(warp):.2f} ms)'
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--pairs', type=int, default=10, help='long start/goal pairs')
    parser.add_argument('--frames-step', type=float, default=25.0, help='m between frames')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument(
        '--fusion-only', action='store_true', help='time the fusion alone (no segmentation)'
    )
    args = parser.parse_args()
    keep_freed_memory()  # as every node does: large per-frame buffers are reused
    print(f'load before: {", ".join(f"{v:.2f}" for v in os.getloadavg())} (1, 5, 15 min)')
    started = time.perf_counter()
    world = make_world(args.seed, (200.0, 200.0), 0.1)
    waypoints = lawnmower(
        world, altitude=60.0, spacing=45.0, step=args.frames_step, margin=30.0, pitch=10.0
    )
    with tempfile.TemporaryDirectory() as folder:
        bag = Path(folder) / 'flight'
        write_flight_bag(bag, world, pinhole(360, 480, 70.0), waypoints, seed=args.seed)
        print(f'world + {len(waypoints)} frames rendered: {time.perf_counter() - started:.1f} s')
        if args.fusion_only:
            alone, cpu = flight_fusion_ms(bag, FUSION_RULES)
            print(
                'projection + fusion of one 360×480 frame, median over the flight (target 10 ms):'
            )
            for rule in FUSION_RULES:
                ms = 1e3 * statistics.median(alone[rule])
                made, made_cpu = alone[f'{rule} made'][0], cpu[f'{rule} made'][0]
                print(
                    f'  {rule:16s} {ms:7.2f} ms alone ({ms / TARGET_MS:4.2f}× the target), '
                    f'{1e3 * statistics.median(cpu[rule]):7.2f} ms CPU; the map made in '
                    f'{1e3 * made:.0f} ms ({1e3 * made_cpu:.0f} CPU)'
                )
            print_reads(bag)
            blank = FusedMap(read_flight(bag).world_geometry, 'latest', DEFAULT_CLASS_COSTS)
            against_one_warp(blank, pinhole(360, 480, 70.0), waypoints[len(waypoints) // 2].pose())
            print(f'load after: {", ".join(f"{v:.2f}" for v in os.getloadavg())}')
            return
        segmenter = load_segmenter(None, 'auto')
        evaluation = evaluate_flight(
            bag, segmenter, Setting('dropout', 8.0, 5, 0), pairs=args.pairs, seed=args.seed
        )
        alone, cpu = flight_fusion_ms(bag, FUSION_RULES)
    g = evaluation.maps['bayesian'].area
    print(f'\nfused map {g.height} × {g.width} cells of {g.resolution:g} m')
    print('projection + fusion of one 360×480 frame, median over the flight (target 10 ms):')
    for rule in FUSION_RULES:
        ms = 1e3 * statistics.median(alone[rule])
        print(
            f'  {rule:16s} {ms:7.2f} ms alone ({ms / TARGET_MS:4.2f}× the target); '
            f'{1e3 * statistics.median(cpu[rule]):7.2f} ms CPU; '
            f'{evaluation.fuse_ms[rule]:6.2f} ms between segmentations'
        )

    fused = evaluation.maps['bayesian']
    against_one_warp(fused, pinhole(360, 480, 70.0), waypoints[len(waypoints) // 2].pose())
    cost = fused.cost(8.0)
    ours, theirs, ratios, same = [], [], [], 0
    for start, goal in corner_pairs(fused.known(), args.pairs, args.seed):
        t0 = time.perf_counter()
        result = plan(cost, start, goal)
        t1 = time.perf_counter()
        other = pyastar2d.astar_path(cost, start, goal, allow_diagonal=True)
        t2 = time.perf_counter()
        ours.append(t1 - t0)
        theirs.append(t2 - t1)
        ratios.append((t2 - t1) / (t1 - t0))
        if other is not None:
            other_cost = float(cost[other[:, 0], other[:, 1]].astype(np.float64).sum())
            same += math.isclose(other_cost, result.cost, rel_tol=1e-5)
    print(f'A* across the 2000 × 2000 fused map, {len(ratios)} corner-to-corner pairs:')
    print(f'  project planner {1e3 * statistics.median(ours):8.1f} ms (median)')
    print(f'  pyastar2d       {1e3 * statistics.median(theirs):8.1f} ms (median)')
    print(f'  pyastar2d time ÷ project time: median {statistics.median(ratios):.2f}×')
    print(f'  path costs equal (rel 1e-5): {same}/{len(ratios)}')

    per_frame = evaluation.projected_frame_accuracy
    print(
        f'\nper-frame pixel accuracy: {evaluation.frame_accuracy:.4f} in the images, '
        f'{per_frame:.4f} projected onto the world ({evaluation.frames.evaluated} frames)'
    )
    print('rule             fused acc  ÷ projected per-frame  coverage  surprise  failed')
    for r in evaluation.results:
        print(
            f'  {r.rule:16s} {r.accuracy:.4f}    {r.accuracy / per_frame:.3f}'
            f'                  {r.coverage:.3f}     {r.summary.mean_surprise:.3f}    '
            f'{r.summary.failed_paths}/{r.summary.paths}'
        )
    print(
        f'\nload after: {", ".join(f"{v:.2f}" for v in os.getloadavg())}; '
        f'total {time.perf_counter() - started:.0f} s'
    )


if __name__ == '__main__':
    main()
