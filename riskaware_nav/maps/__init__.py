"""Cost maps and the area map, without torch.

Grid geometry, the risk-aware cost (Eq. 1), the link-sized compact map, camera projection,
poses and fusion (with a compiled C core).
"""
