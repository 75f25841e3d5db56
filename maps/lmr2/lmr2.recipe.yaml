# The generator arguments that remake this track exactly (see maps/README.md):
#   lmrace maps generate --recipe maps/lmr2/lmr2.recipe.yaml --force
name: lmr2
seed: 7
length: 120.0
width: 2.0
resolution: 0.05
