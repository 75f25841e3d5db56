# The generator arguments that remake this track exactly (see maps/README.md):
#   lmrace maps generate --recipe maps/lmr1/lmr1.recipe.yaml --force
name: lmr1
seed: 1
length: 90.0
width: 2.0
resolution: 0.05
