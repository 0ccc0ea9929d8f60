# Sum-to-one weights (over bases scaled to the expert's mean value), solved
# exactly by a cutting-plane LP (built once in HiGHS) with in-out smoothing;
# stops when the LP bound is within tolerance of the best objective found.
name: cutting_plane
tolerance: 1.0e-3
max_iterations: 300
normalise: true
smoothing: 0.5
