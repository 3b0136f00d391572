"""
CCD line-array sensor node.

quantization, noise, timing and faults of the measurement chain.
"""
