"""Person policies: what walks human_0. A registry like the robot's (``fa_marl.algos.registry``).

A person policy has the robot policy's interface on human_0's side: ``reset(seed)`` at the
start of every episode, ``act(observation, env=None) -> action (2,)`` (human_0's velocities in
[-1, 1]; ``env`` only when ``privileged``), and ``describe()``. The built-in ``scripted``
person is ``fa_marl.envs.ScriptedHuman`` (it walks its route with the navigation stack, from
human_0's observation alone); learned people (an adversary) register here too, and
``--person module:Class`` runs a user's own.
"""

from __future__ import annotations

from typing import Any

from fa_marl.algos.registry import Registry
from fa_marl.config import EnvConfig
from fa_marl.envs.scripted_human import ScriptedHuman

PERSON_POLICIES = Registry(
    "person policy",
    "fa_marl.people",
    {
        "adversary": "fa_marl.algos.adversary.policy",
        "adversary-r2": "fa_marl.algos.adversary.policy",
        "adversary-r3": "fa_marl.algos.adversary.policy",
    },
)
"""Person policies by name; ``scripted`` is the default everywhere."""

DEFAULT_PERSON = "scripted"

PERSON_POLICIES.add("scripted", ScriptedHuman)


def register_person(name: str):
    """Class decorator: make a person policy constructible by ``make_person(name, config)``."""
    return PERSON_POLICIES.register(name)


def person_names() -> list[str]:
    return PERSON_POLICIES.names()


def person_class(name: str) -> type:
    return PERSON_POLICIES.resolve(name)


def make_person(name: str, config: EnvConfig, **kwargs: Any):
    """Build a person policy; bad arguments raise ``PolicyArgumentError`` naming them."""
    return PERSON_POLICIES.make(name, config, **kwargs)
