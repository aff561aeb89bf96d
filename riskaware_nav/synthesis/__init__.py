"""Synthetic aerial scenes and flights, written as rosbag2 bags (no torch).

Scenes painted on a canvas, flights over a synthetic world, and domain shift of a bag.
"""
