"""Training the SDG-Depth network: the paper's objective, augmentation, data, and the loop."""
