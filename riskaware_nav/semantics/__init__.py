"""The shared vocabulary: Aeroscapes classes, their costs and colours, and method names.

Every layer may import it; it imports nothing of the package.
"""
