"""The scripted controllers as zoo algorithms: what ``rl_zoo3.utils.ALGOS`` gets for ``cpfa`` and ``ddsa``."""

from __future__ import annotations

import inspect

from maac_sb3.scripted import CPFA, DDSA


class _ZooScripted:
    """Constructor and ``load`` with the zoo's keywords (``policy``, ``device``, ``tensorboard_log`` ...)."""

    _base: type

    def __init__(self, policy=None, env=None, device="auto", tensorboard_log=None, verbose=0, seed=None,
                 **kwargs):
        if "tensorboard_log" in inspect.signature(super().__init__).parameters:
            kwargs.update(tensorboard_log=tensorboard_log, verbose=verbose)
        super().__init__(env, seed=seed, **kwargs)
        self.tensorboard_log, self.verbose = tensorboard_log, verbose

    @classmethod
    def load(cls, path, env=None, device="auto", seed=None, tensorboard_log=None, verbose=0, **kwargs):
        for zoo_only in ("policy", "policy_kwargs"):
            kwargs.pop(zoo_only, None)
        model = cls._base.load(path, env=env, **kwargs)
        model.__class__ = cls
        model.tensorboard_log, model.verbose = tensorboard_log, verbose
        return model


class ZooCPFA(_ZooScripted, CPFA):
    _base = CPFA


class ZooDDSA(_ZooScripted, DDSA):
    _base = DDSA
