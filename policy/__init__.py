"""RoTri-Diff in torch: the hierarchical diffusion policy of the RoTri-Diff paper.

Entry points: :class:`policy.inference.RoTriDiffPolicy` (checkpoint -> Proposal) and its
:class:`policy.inference.Observation`, :func:`policy.train.train` (and ``rotri-exec train``),
:mod:`policy.configs`. This package file imports nothing, so that ``import policy`` (and the
torch-free modules such as :mod:`policy.evaluation.checkpoints`) do not import torch.
"""
