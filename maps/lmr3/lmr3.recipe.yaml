# The generator arguments that remake this track exactly (see maps/README.md):
#   lmrace maps generate --recipe maps/lmr3/lmr3.recipe.yaml --force
name: lmr3
seed: 3
length: 140.0
width: 2.0
resolution: 0.05
