"""Networks (CycleGAN generator and discriminator; later the depth and pose networks)."""
