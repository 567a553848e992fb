"""KADP's neural network blocks: the point-cloud encoder and the conditional 1D U-Net."""
