"""rosbag2 bags and image encodings (no torch)."""

from __future__ import annotations

from riskaware_nav.io.bags import (
    CAMERA_INFO_TOPIC,
    IMAGE_TOPIC,
    LABEL_TOPIC,
    BagError,
    Frame,
    LabelledImage,
    check_bag,
    open_bag,
    read_frames,
    write_bag,
)
from riskaware_nav.io.images import (
    ENCODINGS,
    MAX_IMAGE_PIXELS,
    ImageError,
    decode_compressed,
    decode_image,
    encode_image,
)

__all__ = [
    'CAMERA_INFO_TOPIC',
    'ENCODINGS',
    'IMAGE_TOPIC',
    'LABEL_TOPIC',
    'MAX_IMAGE_PIXELS',
    'BagError',
    'Frame',
    'ImageError',
    'LabelledImage',
    'check_bag',
    'decode_compressed',
    'decode_image',
    'encode_image',
    'open_bag',
    'read_frames',
    'write_bag',
]
