"""The learned adversarial person (issue 11): its reward (``reward``), the plausibility report
that keeps it a pedestrian (``plausibility``), its training env (``env``: human_0 of N
batched envs against a fixed robot), PPO (``config``, ``train``, ``cli``: ``fa-marl train
adversary``) and the ``adversary`` person policy (``policy``)."""
