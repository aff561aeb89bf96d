"""Synthetic aerial scenes and flights, written as rosbag2 bags (no torch).

Scenes painted on a canvas, flights over a synthetic world, and domain shift of a bag.
"""

from __future__ import annotations

from riskaware_nav.synthesis.canvas import Canvas, Colour, Floats, Style, noise
from riskaware_nav.synthesis.flight import (
    POSE_TOPIC,
    TRAJECTORIES,
    WORLD_INFO_TOPIC,
    WORLD_LABEL_TOPIC,
    FlightBag,
    Waypoint,
    World,
    freeform,
    lawnmower,
    make_world,
    pinhole,
    read_flight,
    render_frame,
    write_flight_bag,
)
from riskaware_nav.synthesis.recipes import RECIPES, SCENE_KINDS, Layer, compose
from riskaware_nav.synthesis.shift import sensor_shift, shift_bag
from riskaware_nav.synthesis.synth import (
    DOMAINS,
    Scene,
    SynthError,
    SynthSummary,
    domain_style,
    render_scene,
    sensor_effects,
    write_dataset,
)

__all__ = [
    'DOMAINS',
    'POSE_TOPIC',
    'RECIPES',
    'SCENE_KINDS',
    'TRAJECTORIES',
    'WORLD_INFO_TOPIC',
    'WORLD_LABEL_TOPIC',
    'Canvas',
    'Colour',
    'FlightBag',
    'Floats',
    'Layer',
    'Scene',
    'Style',
    'SynthError',
    'SynthSummary',
    'Waypoint',
    'World',
    'compose',
    'domain_style',
    'freeform',
    'lawnmower',
    'make_world',
    'noise',
    'pinhole',
    'read_flight',
    'render_frame',
    'render_scene',
    'sensor_effects',
    'sensor_shift',
    'shift_bag',
    'write_dataset',
    'write_flight_bag',
]
