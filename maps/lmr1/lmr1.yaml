image: lmr1.png
resolution: 0.05
origin: [-33.1, -5.85, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.2
