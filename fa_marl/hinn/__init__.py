"""The Human Intent Neural Network (HINN): learn where the person is going.

- ``fa_marl.hinn.features``: the person's feature vector and prediction targets (shared by the
  dataset and the ``hinn`` policy).
- ``fa_marl.hinn.dataset``: parallel, resumable dataset collection into a memory-mapped
  TensorDict (``collect``, ``load_dataset``).
- ``fa_marl.hinn.model``: the MLP, its loss and checkpoints (``HinnNet``, ``HinnPredictor``,
  ``load_checkpoint``).
- ``fa_marl.hinn.train``: training with early stopping (``train``).
- ``fa_marl.hinn.evaluate``: HINN vs CV vs CTRV, ADE/FDE overall / per route / near obstacles.
- ``fa_marl.hinn.cli``: the ``fa-marl collect``, ``train-hinn`` and ``predict-eval`` commands.

The policy that uses the prediction is ``fa_marl.algos.hinn_policy`` (registered as ``hinn``);
the shipped checkpoint is ``fa_marl/checkpoints/hinn_v1.pt`` with its manifest ``hinn_v1.json``.
Submodules import torch; this package module does not.
"""
