"""RoTri-Diff in torch: the hierarchical diffusion policy of the RoTri-Diff paper.

Entry points: :class:`policy.inference.RoTriDiffPolicy` (checkpoint -> Proposal),
:func:`policy.train.train` (and ``rotri-exec train``), :mod:`policy.configs`.
Imported lazily so that ``import policy`` does not import torch.
"""

__all__ = ["Observation", "RoTriDiffPolicy"]


def __getattr__(name):
    if name in __all__:
        from policy import inference

        return getattr(inference, name)
    raise AttributeError(name)
