"""segmentation_node's debug images (segmentation/...), made only for their subscribers."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt

from riskaware_nav.nodes.messages import image_msg
from riskaware_nav.semantics.classes import colorize

if TYPE_CHECKING:
    from rclpy.publisher import Publisher
    from std_msgs.msg import Header

DEBUG_IMAGES = ('labels', 'colour', 'uncertainty', 'uncertainty/heat_map', 'overlay')
"""The debug images besides ``confidence`` (the top mean softmax probability, 32FC1)."""


def publish_debug(
    publishers: dict[str, Publisher],
    header: Header,
    image: npt.NDArray[np.uint8],
    labels: npt.NDArray[np.uint8],
    uncertainty: npt.NDArray[np.float32],
    confidence: npt.NDArray[np.float32],
) -> None:
    """Publish the images of ``publishers`` (DEBUG_IMAGES, confidence) that have a subscriber."""
    wanted = {n for n, pub in publishers.items() if pub.get_subscription_count() > 0}
    if 'confidence' in wanted:
        publishers['confidence'].publish(image_msg(header, confidence, '32FC1'))
    if not wanted - {'confidence'}:
        return
    colour = colorize(labels)
    if 'labels' in wanted:
        publishers['labels'].publish(image_msg(header, labels, 'mono8'))
    if 'colour' in wanted:
        publishers['colour'].publish(image_msg(header, colour, 'rgb8'))
    if 'uncertainty' in wanted:
        publishers['uncertainty'].publish(
            image_msg(header, uncertainty.astype(np.float32), '32FC1')
        )
    if 'uncertainty/heat_map' in wanted:
        scaled = (255 * uncertainty / max(float(uncertainty.max()), 1e-6)).astype(np.uint8)
        heat = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)
        publishers['uncertainty/heat_map'].publish(image_msg(header, heat, 'rgb8'))
    if 'overlay' in wanted:
        resized = cv2.resize(image, (labels.shape[1], labels.shape[0]))
        overlay = cv2.addWeighted(resized, 0.5, colour, 0.5, 0.0)
        publishers['overlay'].publish(image_msg(header, overlay, 'rgb8'))
