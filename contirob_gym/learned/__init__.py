"""Learned models: what the amortised methods, RL policies and trackers learn from ``train``.

The layer between the tasks and sensing (:mod:`contirob_gym.tasks`) and their consumers (the
benchmark's methods, the tracking filters and policies). One module per concern:

========================================  ==================================================
module                                    concern
========================================  ==================================================
:mod:`~contirob_gym.learned.features`     the 27-feature of a sensed shape; training pairs
:mod:`~contirob_gym.learned.lookup`       the look-up table of ``train`` shapes and optima
:mod:`~contirob_gym.learned.regressor`    the regressor's model file and numpy inference
:mod:`~contirob_gym.learned.regressor_training`  its torch training (early stopping on ``val``)
:mod:`~contirob_gym.learned.sb3`          one stable-baselines3 trainer (PPO, SAC)
:mod:`~contirob_gym.learned.records`      the training record of every model; model hashes
:mod:`~contirob_gym.learned.torch_state`  torch's thread count / determinism for a block
========================================  ==================================================

Importing the package imports none of numpy's heavy neighbours (torch, SB3): each module
imports them where they are used.
"""
