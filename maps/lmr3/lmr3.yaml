image: lmr3.png
resolution: 0.05
origin: [-35.65, -29.9, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.2
