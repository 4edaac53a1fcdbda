"""CycleGAN training and translation (paper §3.2.1, Eq. 4: I^{d->x} = G^{d->x}(I^d)).

``images``: image I/O and tensor conversion; ``domains``: which manifest frames form the two domains and
which frames a translation must cover; ``pool``/``schedule``: the original's image pool and LR policy;
``train``: the training loop; ``translate``: applying a generator to manifests and folders;
``stats``: distribution distances used to show that the GAN learns.
"""
