"""GenPlanner shared core: maze, A*, metrics, network, probability paths, samplers, codecs.

Time convention (paper §4, everywhere in this project): data at t = 0, noise at
t = 1.  The flow path is x_t = (1 - t) x_0 + t x_1 with x_1 ~ N(0, I); Euler
integrates from t = 1 down to t = 0.  For DDPM the integer step i in 0..T-1 is
shown to the network as t = (i + 1) / T, so t -> 1 is pure noise there too.
Path maps are in {-1, 1} (path = 1); a cell is on the path when output > 0.
"""
