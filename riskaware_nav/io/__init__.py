"""rosbag2 bags and image encodings (no torch)."""
