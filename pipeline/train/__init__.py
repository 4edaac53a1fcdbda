"""PromptMono training (paper §3.2, §4.2): samples, augmentation, the loss step and the loop."""
