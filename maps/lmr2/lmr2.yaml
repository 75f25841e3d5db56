image: lmr2.png
resolution: 0.05
origin: [-38.75, -30.2, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.2
