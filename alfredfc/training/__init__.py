"""Training and using SHeFU, its ablations and the baseline (the models are ``alfredfc.model``).

``trainer`` trains one run (seeds, torchrun, checkpoints); ``runs`` owns a run folder (its identity, its seed
folders, loading a trained model); ``predict`` scores a split; ``results`` sums seeds up and compares runs;
``distributed`` is the torchrun process group. ``alfredfc evaluate``, ``rank`` and ``compare`` import only what
they use, never the trainer.
"""
