"""Robot and person policies (registries by name), motion predictors and learning agents.

``make_policy(name, config, **kwargs)`` builds a robot policy, ``make_person`` a person
policy; ``policy_names()`` / ``person_names()`` list the registered ones.
"""

from fa_marl.algos.people import make_person, person_names, register_person
from fa_marl.algos.policies import Policy, make_policy, policy_names, register_policy

__all__ = [
    "Policy",
    "make_person",
    "make_policy",
    "person_names",
    "policy_names",
    "register_person",
    "register_policy",
]
